"""The declared interface of every node: parameters, topics and QoS, read from the nodes.

Each node of :data:`aeropend_control.nodes.NODES` is constructed for real (in a context
of its own, on a claimed domain, this host only, never spun), and what it declared is
read back: its parameters with their descriptors and, for those declared with a
:class:`~aeropend_msgs_util.runtime.params.Spec`, the Spec itself (type, range, choices,
default); its publishers and subscriptions with their QoS. The node reference in the
docs is generated from this, and ``tests/test_docs_commands.py`` checks the documented
``ros2 run`` lines against it, so neither can drift from the code.

A node that needs an input to start (the replay node needs a bag) is read up to the
point where it refuses to start: its parameters, and the reason (its topics are the
bag's).
"""

from __future__ import annotations

import importlib
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from aeropend_control.nodes import NODES
from aeropend_msgs_util.runtime.isolation import claim_domain, release_domain
from aeropend_msgs_util.runtime.params import Spec

#: nodes beyond the graph's: name -> (package, executable, module, class)
EXTRA_NODES = {
    'replay': ('aeropend_msgs_util', 'replay', 'aeropend_msgs_util.nodes.replay_node', 'Replayer'),
    'bridge': (
        'aeropend_msgs_util',
        'bridge',
        'aeropend_msgs_util.nodes.bridge_node',
        'BridgeNode',
    ),
}

#: parameters a node needs to be constructed at all (port 0: the bridge binds a free port
#: on 127.0.0.1 for the moment it is read; replay is given a bag that does not exist, so
#: that it declares its parameters and then says why it cannot start)
_NEEDS = {
    'recorder': {'bag_dir': '{tmp}/bag'},
    'bridge': {'port': 0},
    'replay': {'bag': '{tmp}/no-bag'},
}

#: parameters every rclpy node declares
ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')


@dataclass
class Param:
    """One declared parameter."""

    name: str
    default: Any
    type_name: str
    description: str
    read_only: bool
    spec: Spec | None = None
    range: tuple[float, float] | None = None

    def reason(self, value: Any) -> str | None:
        """Return why the node refuses ``value`` for this parameter, or None."""
        if isinstance(self.default, float) and isinstance(value, int):
            value = float(value)  # (as the node does: -p rate_hz:=500)
        if isinstance(self.default, list) and self.default and isinstance(value, list):
            if isinstance(self.default[0], float):
                value = [float(v) if isinstance(v, int) else v for v in value]
        want = Parameter.Type.from_parameter_value(self.default)
        got = Parameter.Type.from_parameter_value(value)
        if want != got and not (isinstance(self.default, list) and value == []):
            return f"'{self.name}' is {want.name.lower()}, got {value!r}"
        return self.spec.reason(value) if self.spec else None


@dataclass
class Endpoint:
    """A publisher or a subscription, with its QoS."""

    topic: str
    type_name: str
    qos: str


@dataclass
class NodeInterface:
    """What one node declares."""

    name: str
    package: str
    executable: str
    cls: str
    doc: str
    params: dict[str, Param] = field(default_factory=dict)
    publishers: list[Endpoint] = field(default_factory=list)
    subscriptions: list[Endpoint] = field(default_factory=list)
    not_started: str | None = None


def all_nodes() -> dict[str, tuple[str, str, str, str]]:
    """Every node with its own executable: name -> (package, executable, module, class)."""
    return {**NODES, **EXTRA_NODES}


def describe_qos(qos) -> str:
    """Return the QoS that decide matching, in one line: ``reliable, volatile, keep last 10``."""
    history = (
        f'keep last {qos.depth}' if qos.history.name == 'KEEP_LAST' else qos.history.name.lower()
    )
    return ', '.join(
        [qos.reliability.name.lower().replace('_', ' '), qos.durability.name.lower(), history]
    )


def _type_name(msg_type) -> str:
    module = msg_type.__module__.split('.')
    return f'{module[0]}/{module[1]}/{msg_type.__name__}'


#: what rclpy itself publishes on every node
ROS_TOPICS = ('/parameter_events', '/rosout')


def _endpoints(items) -> list[Endpoint]:
    return sorted(
        (
            Endpoint(e.topic_name, _type_name(e.msg_type), describe_qos(e.qos_profile))
            for e in items
            if e.topic_name not in ROS_TOPICS
        ),
        key=lambda e: e.topic,
    )


@contextmanager
def _capturing():
    """Keep hold of each node as it is constructed, even when its constructor raises."""
    made: list[Node] = []
    original_init = Node.__init__

    def init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        made.append(self)

    Node.__init__ = init
    try:
        yield made
    finally:
        Node.__init__ = original_init


def read_node(name: str, context) -> NodeInterface:
    """Construct node ``name`` in ``context`` and read what it declares."""
    package, executable, module, cls = all_nodes()[name]
    klass = getattr(importlib.import_module(module), cls)
    doc = (klass.__doc__ or importlib.import_module(module).__doc__ or '').strip()
    info = NodeInterface(name, package, executable, cls, doc.split('\n\n')[0])
    with tempfile.TemporaryDirectory() as tmp, _capturing() as made:
        overrides = [
            Parameter(k, value=v.format(tmp=tmp) if isinstance(v, str) else v)
            for k, v in _NEEDS.get(name, {}).items()
        ]
        node = None
        try:
            node = klass(context=context, parameter_overrides=overrides)
        except Exception as exc:  # (the reason it cannot start without an input)
            info.not_started = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            node = made[0] if made else None
        if node is None:
            return info
        try:
            specs = getattr(node, '_specs', {})
            for pname, p in sorted(node._parameters.items()):
                if pname in ROS_PARAMETERS:
                    continue
                d = node._descriptors[pname]
                rng = None
                if d.floating_point_range:
                    r = d.floating_point_range[0]
                    rng = (r.from_value, r.to_value)
                elif d.integer_range:
                    r = d.integer_range[0]
                    rng = (r.from_value, r.to_value)
                spec = specs.get(pname)
                info.params[pname] = Param(
                    pname,
                    spec.default if spec else p.value,
                    p.type_.name.lower(),
                    spec.description if spec else d.description,
                    d.read_only,
                    spec,
                    (spec.min, spec.max) if spec and spec.min is not None else rng,
                )
            info.publishers = _endpoints(node.publishers)
            info.subscriptions = _endpoints(node.subscriptions)
        finally:
            node.destroy_node()
    return info


def read_all(names=None) -> dict[str, NodeInterface]:
    """Read every node (or ``names``) in a context of its own, on a claimed domain."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = claim_domain()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=None)
    try:
        return {n: read_node(n, context) for n in (names or all_nodes())}
    finally:
        context.try_shutdown()
        release_domain(domain)
