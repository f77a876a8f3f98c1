"""Recorder node: writes subscribed topics, as the exact CDR wire bytes, to a rosbag2 MCAP bag.

Parameters (all with descriptors):

* ``bag_dir`` (string, required, read-only): bag folder to create; it must not
  exist or be empty. The MCAP file is ``<bag_dir>/<basename>_0.mcap``.
* ``topics`` (string array, read-only): topics to record (relative names are
  resolved against the node namespace). Unset or empty: record every topic in
  the node's namespace plus ``/clock`` (hidden topics, ``/rosout`` and
  ``/parameter_events`` excluded), rediscovered every 0.2 s of wall time.
* ``use_sim_time`` (the standard one): if true, a message's log time is the node
  clock (sim time from ``/clock``); otherwise wall time (``time.time_ns()``).

QoS: a topic is subscribed once at least one publisher is seen, with
KEEP_LAST(1000) history and reliability/durability adapted to the offers like
rosbag2 does: RELIABLE when every publisher is reliable (so a reliable
publisher's samples are retransmitted to us, never dropped on the wire), else
BEST_EFFORT (the only choice that matches a best-effort publisher);
TRANSIENT_LOCAL when every publisher offers it (latched data), else VOLATILE.
The depth 1000 queue (rather than KEEP_ALL) bounds memory and keeps a stalled
recorder from blocking reliable publishers (with KEEP_ALL a full reader
history makes a reliable DDS writer wait), while absorbing more than a second
of backlog at 500 Hz. ``/clock`` follows the same rule: the aeropend plant publishes it
reliably, and a best-effort subscription lost samples of it at 1 kHz.
"""

from __future__ import annotations

import importlib
import signal
import sys
import threading
import time
from typing import Iterable, Optional

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from aeropend_msgs_util.bag import BagError, BagWriter
from aeropend_msgs_util.matching import MatchReporter

CLOCK_TOPIC = '/clock'
DISCOVERY_PERIOD_S = 0.2
RECORD_DEPTH = 1000
_EXCLUDED_AUTO = frozenset({'/rosout', '/parameter_events'})


def _import_message(type_name: str):
    """``'pkg/msg/Type'`` -> the generated Python message class."""
    parts = type_name.split('/')
    if len(parts) != 3:
        raise ValueError(f'not a message type name: {type_name!r}')
    module = importlib.import_module(f'{parts[0]}.{parts[1]}')
    return getattr(module, parts[2])


def _duration_yaml(duration) -> dict:
    ns = int(getattr(duration, 'nanoseconds', duration))
    sec, nsec = divmod(max(ns, 0), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def _policy_name(value) -> str:
    name = getattr(value, 'name', None)
    return name.lower() if name else 'unknown'


def qos_profiles_yaml(profiles: Iterable[QoSProfile]) -> str:
    """Serialize QoS profiles the way rosbag2 (metadata version 9) does: a YAML list with
    lower-case policy names and ``{sec, nsec}`` durations; '' for no profiles."""
    import yaml

    items = [
        {
            'history': _policy_name(q.history),
            'depth': int(q.depth),
            'reliability': _policy_name(q.reliability),
            'durability': _policy_name(q.durability),
            'deadline': _duration_yaml(q.deadline),
            'lifespan': _duration_yaml(q.lifespan),
            'liveliness': _policy_name(q.liveliness),
            'liveliness_lease_duration': _duration_yaml(q.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': bool(q.avoid_ros_namespace_conventions),
        }
        for q in profiles
    ]
    return yaml.safe_dump(items, sort_keys=False) if items else ''


def _is_hidden(name: str) -> bool:
    return any(token.startswith('_') for token in name.split('/') if token)


def _sanitize_overrides(kwargs: dict) -> None:
    """rclpy re-infers an override's type from its value, so ``topics=[]`` would arrive as an
    empty BYTE_ARRAY and clash with the STRING_ARRAY declaration: drop it (= unset = all)."""
    overrides = kwargs.get('parameter_overrides')
    if overrides:
        kwargs['parameter_overrides'] = [
            p for p in overrides if not (p.name == 'topics' and not p.value)]


class Recorder(Node):
    """Record topics (raw CDR) into a rosbag2 MCAP bag; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        _sanitize_overrides(kwargs)
        super().__init__('recorder', **kwargs)
        self._lock = threading.Lock()
        self._bag: Optional[BagWriter] = None
        self._subs: dict = {}
        self._types: dict[str, str] = {}
        self._skipped: set[str] = set()
        self._message_count = 0
        try:
            bag_dir = self.declare_parameter(
                'bag_dir', '',
                ParameterDescriptor(
                    type=ParameterType.PARAMETER_STRING, read_only=True,
                    description='Bag folder to create (must not exist or be empty). Required.'),
            ).value
            topics_descriptor = ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
                description='Topics to record; unset/empty records every topic in the '
                            "node's namespace and /clock.")
            try:
                topics = self.declare_parameter(
                    'topics', Parameter.Type.STRING_ARRAY, topics_descriptor).value
            except InvalidParameterTypeException:
                # e.g. `-p topics:=[]` from the command line: an empty list of unknown type
                override = getattr(self, '_parameter_overrides', {}).get('topics')
                if override is None or override.value:
                    raise
                topics = self.declare_parameter(
                    'topics', Parameter.Type.STRING_ARRAY, topics_descriptor,
                    ignore_override=True).value
            custom = self.declare_parameter(
                'custom_data', [''],
                ParameterDescriptor(
                    type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
                    description='key=value labels written to metadata.yaml custom_data '
                                '(e.g. open_loop=true)')).value
            custom_data = dict(item.split('=', 1) for item in custom if '=' in item)
            if not bag_dir or not str(bag_dir).strip():
                raise ValueError("parameter 'bag_dir' is required and must be a non-empty path")
            self._requested: Optional[set[str]] = None
            if topics:
                self._requested = {self.resolve_topic_name(t) for t in topics}
            self._bag = BagWriter(bag_dir, custom_data=custom_data)
        except BaseException:
            super().destroy_node()
            raise
        self.bag_path = self._bag.path
        self._discover()
        self._timer = self.create_timer(
            DISCOVERY_PERIOD_S, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'recording {sorted(self._requested) if self._requested else "all topics"} '
            f'to {self._bag.mcap_path}')

    # -- public API ---------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        return self._message_count

    @property
    def recorded_topics(self) -> dict[str, str]:
        """``{topic: type}`` of the topics subscribed so far."""
        return dict(self._types)

    def matched(self, topic_names: Iterable[str]) -> bool:
        """True if every named topic has a recorder subscription with at least one matched
        publisher (names are resolved like the ``topics`` parameter)."""
        for name in topic_names:
            sub = self._subs.get(self.resolve_topic_name(name))
            if sub is None or sub.get_publisher_count() < 1:
                return False
        return True

    def close_bag(self) -> None:
        """Finalize the bag (summary, metadata.yaml). Idempotent; later messages are dropped."""
        with self._lock:
            bag, self._bag = self._bag, None
        if bag is not None:
            bag.close()
            self.get_logger().info(
                f'bag closed: {bag.path} ({bag.message_count} messages)')

    def destroy_node(self) -> None:
        try:
            self.close_bag()
        finally:
            super().destroy_node()

    # -- internals ----------------------------------------------------------------------
    def _wanted(self, name: str) -> bool:
        if self._requested is not None:
            return name in self._requested
        if name == CLOCK_TOPIC:
            return True
        if name in _EXCLUDED_AUTO or _is_hidden(name):
            return False
        ns = self.get_namespace().rstrip('/')
        return name.startswith(ns + '/')

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or name in self._skipped or not self._wanted(name):
                continue
            if self.count_publishers(name) < 1:
                continue  # subscribe once offers are known, so the QoS can adapt to them
            if len(types) > 1:
                self.get_logger().warning(
                    f'topic {name} has several types {types}; recording {types[0]}')
            self._subscribe(name, types[0])

    def _qos_for(self, name: str, offers) -> QoSProfile:
        profiles = [o.qos_profile for o in offers]
        reliable = bool(profiles) and all(
            p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
        latched = bool(profiles) and all(
            p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
        if not reliable and any(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles):
            self.get_logger().warning(
                f'publishers on {name} mix reliable and best-effort QoS; subscribing best-effort')
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                        else DurabilityPolicy.VOLATILE))

    def _subscribe(self, name: str, type_name: str) -> None:
        try:
            msg_type = _import_message(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            self._skipped.add(name)
            self.get_logger().error(f'cannot record {name}: type {type_name} unavailable ({exc})')
            return
        offers = self.get_publishers_info_by_topic(name)
        type_hash = ''
        for offer in offers:
            h = getattr(offer, 'topic_type_hash', None)
            if h is not None and getattr(h, 'version', -1) > 0:
                type_hash = str(h)
                break
        try:
            with self._lock:
                if self._bag is None:
                    return
                self._bag.add_topic(name, type_name,
                                    qos_profiles_yaml([o.qos_profile for o in offers]),
                                    type_hash)
        except Exception as exc:  # e.g. .msg file not installed
            self._skipped.add(name)
            self.get_logger().error(f'cannot record {name} ({type_name}): {exc}')
            return
        qos = self._qos_for(name, offers)

        def on_message(data: bytes, info, _topic: str = name) -> None:
            self._on_message(_topic, data, info)

        self._subs[name] = self.create_subscription(msg_type, name, on_message, qos, raw=True)
        self._types[name] = type_name
        self.get_logger().info(
            f'recording {name} [{type_name}] ({qos.reliability.name.lower()}, '
            f'{qos.durability.name.lower()}, depth {qos.depth})')

    def _now_ns(self) -> int:
        if self.get_parameter('use_sim_time').value:
            return self.get_clock().now().nanoseconds
        return time.time_ns()

    def _on_message(self, topic: str, data: bytes, info) -> None:
        log_time = self._now_ns()
        publish_time = None
        if isinstance(info, dict):
            publish_time = info.get('source_timestamp') or None
        with self._lock:
            if self._bag is None:
                return
            self._bag.write(topic, data, log_time, publish_time)
            self._message_count += 1


def drain(executor, node: Recorder, quiet: float = 0.3, limit: float = 5.0) -> None:
    """Take what is still queued after a stop signal: until nothing new came for
    ``quiet`` seconds (at most ``limit``), so a stop right after the last sample was
    published does not lose it."""
    t_end = time.monotonic() + limit
    count, t_count = node.message_count, time.monotonic()
    while executor.context.ok() and time.monotonic() < t_end \
            and time.monotonic() - t_count < quiet:
        executor.spin_once(timeout_sec=0.05)
        if node.message_count != count:
            count, t_count = node.message_count, time.monotonic()


def main(args: Optional[list[str]] = None) -> int:
    """Run the recorder until SIGINT/SIGTERM or context shutdown, then finalize the bag."""
    # Our own SIGINT/SIGTERM handlers only set a flag, so a signal never interrupts a write
    # half-way; the loop below then exits and the bag is closed. A second signal falls back
    # to KeyboardInterrupt.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum, _frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node: Optional[Recorder] = None
    status = 0
    try:
        node = Recorder()
        MatchReporter(node)   # lets a supervisor start the loop once everything matched
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        drain(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (BagError, ValueError, ParameterException) as exc:
        print(f'[ERROR] {exc}', file=sys.stderr)
        status = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return status


if __name__ == '__main__':
    sys.exit(main())
