"""The graph's parameters for the bridge's Foxglove clients (the *Parameters* capability).

They go through each node's own ``rcl_interfaces`` parameter services, as ``ros2 param``
and foxglove_bridge reach them, so a refusal is the node's own, with its reason. A
parameter is named ``<node's full name>.<parameter>``, as foxglove_bridge names them.

The SDK calls these from its own threads; the service calls go out from the bridge node
(spun by its executor) and are waited on here, ``CALL_TIMEOUT_S`` each, asked again once
(why: docs/notes/foxglove-bridge.md).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from foxglove.websocket import ParameterType
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType as RosType
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.parameter import parameter_value_to_python

import foxglove

#: wall seconds one parameter-service call is waited for (then asked once more)
CALL_TIMEOUT_S = 2.0
ATTEMPTS = 2

#: the rcl type of a value a client sends, by the type the parameter has now: the app's
#: numbers are JSON numbers (1 for 1.0), so a double stays a double
_ARRAYS = {
    RosType.PARAMETER_BOOL_ARRAY: ('bool_array_value', bool),
    RosType.PARAMETER_INTEGER_ARRAY: ('integer_array_value', int),
    RosType.PARAMETER_DOUBLE_ARRAY: ('double_array_value', float),
    RosType.PARAMETER_STRING_ARRAY: ('string_array_value', str),
}


class ParameterRefused(ValueError):
    """A value a client sent that the parameter's type cannot hold."""


def to_foxglove(name: str, value: ParameterValue) -> foxglove.Parameter | None:
    """Convert a ROS parameter value to the SDK's parameter ``name`` (None: not set)."""
    if value.type == RosType.PARAMETER_NOT_SET:
        return None
    native = parameter_value_to_python(value)
    if value.type == RosType.PARAMETER_DOUBLE:
        return foxglove.Parameter(name, value=float(native), type=ParameterType.Float64)
    if value.type == RosType.PARAMETER_DOUBLE_ARRAY:
        return foxglove.Parameter(
            name, value=[float(v) for v in native], type=ParameterType.Float64Array
        )
    if value.type == RosType.PARAMETER_BYTE_ARRAY:
        return foxglove.Parameter(name, value=bytes(native), type=ParameterType.ByteArray)
    if value.type in (RosType.PARAMETER_INTEGER_ARRAY, RosType.PARAMETER_BOOL_ARRAY):
        native = list(native)
    elif value.type == RosType.PARAMETER_STRING_ARRAY:
        native = [str(v) for v in native]
    return foxglove.Parameter(name, value=native)


def _integral(v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v):
        raise ParameterRefused(f'{v!r} is not an integer')
    return int(v)


def to_ros(value: Any, current: int) -> ParameterValue:
    """Convert a client's value to a ParameterValue of the parameter's type ``current``.

    A client's numbers are JSON numbers (1 for 1.0), so the type comes from the
    parameter as it is now, not from the value.

    Raises
    ------
    ParameterRefused
        The type cannot hold the value, or the parameter is not set.
    """
    out = ParameterValue(type=current)
    if value is None:
        raise ParameterRefused('a parameter cannot be unset from a client')
    if current == RosType.PARAMETER_BOOL:
        if not isinstance(value, bool):
            raise ParameterRefused(f'{value!r} is not a bool')
        out.bool_value = value
    elif current == RosType.PARAMETER_INTEGER:
        out.integer_value = _integral(value)
    elif current == RosType.PARAMETER_DOUBLE:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterRefused(f'{value!r} is not a number')
        out.double_value = float(value)
    elif current == RosType.PARAMETER_STRING:
        if not isinstance(value, str):
            raise ParameterRefused(f'{value!r} is not a string')
        out.string_value = value
    elif current == RosType.PARAMETER_BYTE_ARRAY:
        out.byte_array_value = [bytes([b]) for b in bytes(value)]
    elif current in _ARRAYS:
        field, kind = _ARRAYS[current]
        if not isinstance(value, (list, tuple)):
            raise ParameterRefused(f'{value!r} is not an array')
        if kind is int:
            items = [_integral(v) for v in value]
        elif kind is float:
            if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
                raise ParameterRefused(f'{value!r} is not an array of numbers')
            items = [float(v) for v in value]
        elif any(not isinstance(v, kind) for v in value):
            raise ParameterRefused(f'{value!r} is not an array of {kind.__name__}')
        else:
            items = list(value)
        setattr(out, field, items)
    else:
        raise ParameterRefused('a parameter that is not set cannot be set from a client')
    return out


def split_name(name: str) -> tuple[str, str]:
    """Split ``/ns/node.param`` into (``/ns/node``, ``param``); a node's name has no dot.

    Raises
    ------
    ParameterRefused
        Not ``<node>.<parameter>``.
    """
    node, dot, param = name.partition('.')
    if not dot or not node.startswith('/') or not param:
        raise ParameterRefused(f"{name!r} is not '<node>.<parameter>'")
    return node, param


class _Remote:
    """The three parameter services of one node."""

    def __init__(self, node, fqn: str) -> None:
        self.list = node.create_client(ListParameters, f'{fqn}/list_parameters')
        self.get = node.create_client(GetParameters, f'{fqn}/get_parameters')
        self.set = node.create_client(SetParameters, f'{fqn}/set_parameters')


class GraphParameters:
    """Get and set the parameters of the nodes ``nodes()`` names, for the SDK's listener.

    Parameters
    ----------
    node : rclpy.node.Node
        The bridge: it makes the service clients, from its executor's thread, in
        :meth:`refresh`.
    nodes : callable
        Returns the full names of the graph's nodes.
    say : callable
        ``say(text)`` tells the clients (a status message) what a node refused and why.
    """

    def __init__(self, node, nodes: Callable[[], list[str]], say: Callable[[str], None]):
        self._node = node
        self._nodes = nodes
        self._say = say
        self._remotes: dict[str, _Remote] = {}
        self._lock = threading.Lock()

    def refresh(self) -> None:
        """Make service clients for nodes that appeared (call from the node's executor)."""
        for fqn in self._nodes():
            if fqn not in self._remotes:
                remote = _Remote(self._node, fqn)
                with self._lock:
                    self._remotes[fqn] = remote

    def _remote(self, fqn: str) -> _Remote | None:
        with self._lock:
            return self._remotes.get(fqn)

    def _call(self, client, request):
        """Call and wait; return the response, or None (the node is gone or not answering)."""
        for _ in range(ATTEMPTS):
            if not client.service_is_ready():
                if not client.wait_for_service(timeout_sec=CALL_TIMEOUT_S):
                    return None
            done = threading.Event()
            future = client.call_async(request)
            future.add_done_callback(lambda _f, d=done: d.set())
            if done.wait(CALL_TIMEOUT_S) and future.result() is not None:
                return future.result()
            future.cancel()
        return None

    def _values(self, fqn: str, names: list[str] | None) -> dict[str, ParameterValue]:
        remote = self._remote(fqn)
        if remote is None:
            return {}
        if names is None:
            listed = self._call(remote.list, ListParameters.Request())
            if listed is None:
                self._say(f'{fqn}: no answer from its parameter services')
                return {}
            names = list(listed.result.names)
        if not names:
            return {}
        got = self._call(remote.get, GetParameters.Request(names=names))
        if got is None:
            self._say(f'{fqn}: no answer from its parameter services')
            return {}
        # (another node's answer: a value it did not send is a parameter not reported)
        return dict(zip(names, got.values, strict=False))

    def get(self, names: list[str]) -> list[foxglove.Parameter]:
        """Return the parameters named (``[]``: every parameter of every node)."""
        wanted: dict[str, list[str] | None] = {}
        if names:
            for name in names:
                try:
                    fqn, param = split_name(name)
                except ParameterRefused as exc:
                    self._say(str(exc))
                    continue
                wanted.setdefault(fqn, []).append(param)
        else:
            wanted = {fqn: None for fqn in self._nodes()}
        out = []
        for fqn, params in wanted.items():
            for param, value in self._values(fqn, params).items():
                p = to_foxglove(f'{fqn}.{param}', value)
                if p is not None:
                    out.append(p)
        return out

    def set(self, parameters: list[foxglove.Parameter]) -> list[foxglove.Parameter]:
        """Set each parameter through its node's service.

        What a node refuses is said to the clients with its reason.

        Returns
        -------
        list of foxglove.Parameter
            The parameters' values after the request (the refused keep the node's value).
        """
        by_node: dict[str, list[tuple[str, Any]]] = {}
        for p in parameters:
            try:
                fqn, param = split_name(p.name)
            except ParameterRefused as exc:
                self._say(str(exc))
                continue
            by_node.setdefault(fqn, []).append((param, p.get_value()))
        for fqn, items in by_node.items():
            remote = self._remote(fqn)
            if remote is None:
                self._say(f'{fqn}: no such node in the graph; nothing set')
                continue
            current = self._values(fqn, [name for name, _ in items])
            request = SetParameters.Request()
            for name, value in items:
                try:
                    typed = to_ros(value, current.get(name, ParameterValue()).type)
                except ParameterRefused as exc:
                    self._say(f'{fqn}: {name} not set: {exc}')
                    continue
                request.parameters.append(ParameterMsg(name=name, value=typed))
            if not request.parameters:
                continue
            response = self._call(remote.set, request)
            if response is None:
                self._say(f'{fqn}: no answer to setting {[p.name for p in request.parameters]}')
                continue
            for msg, result in zip(request.parameters, response.results, strict=False):
                if not result.successful:
                    self._say(f'{fqn}: {msg.name} not set: {result.reason}')
        return self.get([p.name for p in parameters])
