"""The graph's services for the bridge's Foxglove clients (the *Services* capability).

As foxglove_bridge offers them: each service of the namespace is advertised with its
request and response definitions (``ros2msg``, as the app's Service Call panel encodes
them) and called through an rclpy client, CDR in and out. A service whose type is not
installed here (or has no ``.srv`` file) is not advertised.

A call waits ``CALL_TIMEOUT_S`` for the node's answer; no answer, no server, or a request
that is not CDR of the service's request type fail the call with that reason (the SDK
sends the client a ``serviceCallFailure`` with the error's text).
"""

from __future__ import annotations

import importlib
import threading
from typing import Any

from rclpy.serialization import deserialize_message, serialize_message

import foxglove

from ..bag import DEFINITION_SEPARATOR, message_definition
from ..bag.definitions import definition_dependencies, share_dirs

#: wall seconds a client's service call waits for the node's answer
CALL_TIMEOUT_S = 5.0
_SECTION = f'\n{DEFINITION_SEPARATOR}\nMSG: '


class ServiceCallError(RuntimeError):
    """Why a client's service call failed (its text goes to the client)."""


def _srv_text(pkg: str, name: str) -> str:
    for share in share_dirs():
        candidate = share / pkg / 'srv' / f'{name}.srv'
        if candidate.is_file():
            return candidate.read_text(encoding='utf-8')
    raise ServiceCallError(f'no .srv file for {pkg}/srv/{name}')


def _with_dependencies(text: str, pkg: str) -> str:
    """Append to a request or response text its dependencies' definitions, each once."""
    sections: dict[str, str] = {}
    for dep in definition_dependencies(text, pkg):
        first, *rest = message_definition(dep).split(_SECTION)
        sections.setdefault(dep, first)
        for part in rest:
            name, _, body = part.partition('\n')
            sections.setdefault(name, body)
    return text + ''.join(f'{_SECTION}{name}\n{body}' for name, body in sections.items())


def service_definitions(type_name: str) -> tuple[str, str]:
    """Return the ``(request, response)`` ros2msg definitions of ``pkg/srv/Name``.

    Raises
    ------
    ServiceCallError
        Not a service type, no ``.srv`` file, or no ``---`` in it.
    """
    pkg, kind, name = type_name.split('/')
    if kind != 'srv':
        raise ServiceCallError(f'not a service type: {type_name}')
    request, sep, response = _srv_text(pkg, name).partition('\n---')
    if not sep:
        raise ServiceCallError(f'{type_name}: no --- between request and response')
    return _with_dependencies(request, pkg), _with_dependencies(response.lstrip('-\n'), pkg)


def service_class(type_name: str) -> Any:
    """Import the generated Python service class of ``'pkg/srv/Name'``."""
    pkg, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.srv'), name)


def _schema(type_name: str) -> foxglove.ServiceSchema:
    request, response = service_definitions(type_name)

    def message(suffix: str, text: str) -> foxglove.MessageSchema:
        return foxglove.MessageSchema(
            encoding='cdr',
            schema=foxglove.Schema(
                name=f'{type_name}_{suffix}', encoding='ros2msg', data=text.encode()
            ),
        )

    return foxglove.ServiceSchema(
        name=type_name, request=message('Request', request), response=message('Response', response)
    )


class GraphServices:
    """Advertise the graph's services to the server, and call them for clients.

    ``node``: the bridge (it makes the clients, in :meth:`refresh`, from its executor);
    ``server()``: the SDK's server.
    """

    def __init__(self, node, server) -> None:
        self._node = node
        self._server = server
        self._clients: dict[str, tuple[Any, Any]] = {}  # name -> (rclpy client, class)
        self._lock = threading.Lock()
        self.failed: dict[str, str] = {}  # services not offered, and why

    def refresh(self, services: dict[str, list[str]], types: dict[str, str]) -> None:
        """Offer the services not offered yet, and withdraw those gone.

        Parameters
        ----------
        services : dict
            The services of a :func:`~.foxglove_graph.graph_picture`.
        types : dict
            Service name -> type.
        """
        new = []
        for name in sorted(set(services) - set(self._clients) - set(self.failed)):
            type_name = types.get(name)
            try:
                cls = service_class(type_name)
                schema = _schema(type_name)
            except Exception as exc:  # a type not installed here, a .srv missing
                self.failed[name] = f'{type_name}: {exc}'
                continue
            client = self._node.create_client(cls, name)
            with self._lock:
                self._clients[name] = (client, cls)
            new.append(foxglove.Service(name, schema=schema, handler=self._call))
        if new:
            self._server().add_services(new)
        gone = [name for name in self._clients if name not in services]
        if gone:
            self._server().remove_services(gone)
            with self._lock:
                for name in gone:
                    client, _ = self._clients.pop(name)
                    self._node.destroy_client(client)

    def _call(self, request: foxglove.ServiceRequest) -> bytes:
        with self._lock:
            found = self._clients.get(request.service_name)
        if found is None:
            raise ServiceCallError(f'{request.service_name}: no such service in the graph')
        client, cls = found
        if request.encoding != 'cdr':
            raise ServiceCallError(f"encoding {request.encoding!r}: the bridge takes 'cdr'")
        try:
            msg = deserialize_message(bytes(request.payload), cls.Request)
        except Exception as exc:  # the client's bytes
            raise ServiceCallError(f'not a {cls.__name__} request in CDR: {exc}') from None
        if not client.service_is_ready():
            raise ServiceCallError(f'{request.service_name}: no server answers')
        done = threading.Event()
        future = client.call_async(msg)
        future.add_done_callback(lambda _f, d=done: d.set())
        if not done.wait(CALL_TIMEOUT_S) or future.result() is None:
            future.cancel()
            raise ServiceCallError(
                f'{request.service_name}: no answer within {CALL_TIMEOUT_S:g} s'
            )
        return serialize_message(future.result())
