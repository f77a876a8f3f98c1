"""Recorder node: writes subscribed topics, as the exact CDR wire bytes, to a rosbag2 MCAP bag.

Parameters (all with descriptors):

* ``bag_dir`` (string, required, read-only): bag folder to create; it must not
  exist or be empty. The MCAP file is ``<bag_dir>/<basename>_0.mcap``.
* ``topics`` (string array, read-only): topics to record (relative names are
  resolved against the node namespace). Unset or empty: record every topic in
  the node's namespace plus ``/clock`` (hidden topics, ``/rosout`` and
  ``/parameter_events`` excluded), rediscovered every 0.2 s of wall time.
* ``custom_data`` (string array, read-only): ``key=value`` labels for metadata.yaml's
  ``custom_data``.
* ``min_free_mb`` (double, read-only, default ``DEFAULT_MIN_FREE_MB``): while the bag's
  file system has less free space than this (checked every second), one warning line
  and WARN on ``diagnostics``; 0 never warns. A full disk then stops the recording
  (ERROR, exit 1).
* ``use_sim_time`` (the standard one): if true, a message's log time is the sim time
  at which it was received: the newest ``/clock`` received before it. Messages that
  arrive before the first /clock are held (up to ``EARLY_LIMIT``) and logged at that
  first /clock, never at 0. Otherwise the log time is the wall time of reception.

Nothing is lost silently: each writer numbers its samples (the DDS publication sequence
number), so a gap in one topic's numbers is messages the recorder never got (the
middleware dropped them, or its queue overflowed). Per-topic counts go to the log
(throttled) and to ``metadata.yaml`` (``custom_data: messages_lost``). The bag is
flushed every ``FLUSH_PERIOD_S`` of wall time (complete chunks: by a timer, and by the
write that finds the deadline passed, so a backlog the executor works through late is
flushed too) and metadata.yaml rewritten every ``METADATA_PERIOD_S``. A SIGKILL loses
what came since the last chunk and what DDS still held for the recorder (see the
README's fault table for the bound measured); ``aeropend reindex BAG`` repairs the bag,
and the repaired bag says where it ends (``custom_data: repaired``).

QoS: a topic is subscribed once a publisher is seen, KEEP_LAST(``RECORD_DEPTH``), RELIABLE
if every publisher is reliable (else BEST_EFFORT), TRANSIENT_LOCAL if every publisher
offers it (else VOLATILE), as rosbag2 adapts to the offers; ``/clock`` too. Why, and the
figures: docs/notes/nodes.md.
"""

from __future__ import annotations

import math
import os
import struct
import sys
import threading
import time
from collections.abc import Iterable

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from aeropend_msgs_util.bag import BagError, BagWriter
from aeropend_msgs_util.oserrors import os_error_text
from aeropend_msgs_util.runtime.inputs import follow_sim_time, with_message_info
from aeropend_msgs_util.runtime.messages import NS_PER_S
from aeropend_msgs_util.runtime.qos import CLOCK_QOS
from aeropend_msgs_util.runtime.spin import node_main
from aeropend_msgs_util.runtime.status import ERROR, OK, WARN, Diagnostics, Throttle
from aeropend_msgs_util.runtime.topic_selection import (
    TopicSelection,
    import_message,
    sanitize_overrides,
)

DISCOVERY_PERIOD_S = 0.2
#: wall seconds between completed chunks: small, frequent stalls rather than large ones,
#: for a recorder in the loop's own process. Not smaller: the MCAP writer keeps every
#: chunk's index until it closes the bag (figures: docs/notes/nodes.md)
FLUSH_PERIOD_S = 0.1
METADATA_PERIOD_S = 1.0
RECORD_DEPTH = 1000
#: free space (MB, 1e6 bytes) under which the recorder warns: a 1 kHz scenario's bag grows
#: about 0.75 MB per second of run (7.5 MB for breganon-pi-step's 10 s), so 1000 MB is
#: some 20 minutes of such a recording left to act in
DEFAULT_MIN_FREE_MB = 1000.0
EARLY_LIMIT = 100_000  # messages held before the first /clock (then counted as lost)


def _duration_yaml(duration) -> dict:
    ns = int(getattr(duration, 'nanoseconds', duration))
    sec, nsec = divmod(max(ns, 0), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def _policy_name(value) -> str:
    name = getattr(value, 'name', None)
    return name.lower() if name else 'unknown'


def qos_profiles_yaml(profiles: Iterable[QoSProfile]) -> str:
    """Serialize QoS profiles the way rosbag2 (metadata version 9) does.

    Returns
    -------
    str
        A YAML list with lower-case policy names and ``{sec, nsec}`` durations; ``''``
        for no profiles.
    """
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


class Recorder(Node):
    """Record topics (raw CDR) into a rosbag2 MCAP bag; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        sanitize_overrides(kwargs)
        super().__init__('recorder', **kwargs)
        self._lock = threading.Lock()
        self._bag: BagWriter | None = None
        self._subs: dict = {}
        self._types: dict[str, str] = {}
        self._message_count = 0
        self.failed = False  # a write failed (a full disk): the executable exits non-zero
        self.write_error: str | None = None
        self.dropped = 0  # messages not written since
        self._sequences: dict[str, int] = {}  # topic -> last publication sequence number
        self._several_writers: set[str] = set()  # topics whose losses cannot be counted
        self._writer_gids: dict[str, set[bytes]] = {}  # topic -> every writer seen on it
        self.lost: dict[str, int] = {}  # topic -> messages known lost
        #: topic -> messages its writers published before reaching us (not losses: a
        #: volatile reader gets what is published once it is matched; said, not counted)
        self.before_match: dict[str, int] = {}
        self._early: list[tuple[str, bytes, int]] = []  # (topic, data, received) before /clock
        self._sim_now: int | None = None  # sim time of the newest /clock received
        self._log = Throttle(self.get_logger())
        self._metadata_written = 0.0
        self._chunk_ended = time.monotonic()  # when the last chunk was completed
        self.free_mb: float | None = None  # free space where the bag is, as last checked
        self.low_space = ''  # the warning while free space is under min_free_mb
        try:
            bag_dir = self.declare_parameter(
                'bag_dir',
                '',
                ParameterDescriptor(
                    type=ParameterType.PARAMETER_STRING,
                    read_only=True,
                    description='Bag folder to create (must not exist or be empty). Required.',
                ),
            ).value
            self.topics = TopicSelection(self, 'record')
            custom = self.declare_parameter(
                'custom_data',
                [''],
                ParameterDescriptor(
                    type=ParameterType.PARAMETER_STRING_ARRAY,
                    read_only=True,
                    description='key=value labels written to metadata.yaml custom_data '
                    '(e.g. open_loop=true)',
                ),
            ).value
            custom_data = dict(item.split('=', 1) for item in custom if '=' in item)
            self.min_free_mb = self.declare_parameter(
                'min_free_mb',
                DEFAULT_MIN_FREE_MB,
                ParameterDescriptor(
                    type=ParameterType.PARAMETER_DOUBLE,
                    read_only=True,
                    description='warn (log, diagnostics WARN) while the file system of the '
                    'bag has less free space than this, in MB (1e6 bytes); 0: never',
                ),
            ).value
            if not math.isfinite(self.min_free_mb) or self.min_free_mb < 0:
                raise ValueError(
                    f"parameter 'min_free_mb' must be a finite number of MB >= 0, got "
                    f'{self.min_free_mb!r}'
                )
            if not bag_dir or not str(bag_dir).strip():
                raise ValueError("parameter 'bag_dir' is required and must be a non-empty path")
            self._bag = BagWriter(bag_dir, custom_data=custom_data)
        except BaseException:
            super().destroy_node()
            raise
        self.bag_path = self._bag.path
        self.clock_topic = self.topics.clock_topic  # remaps apply
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.set_sim_time = follow_sim_time(self)  # from the clock it records or times by
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.sim_time and not self.topics.wanted(self.clock_topic):
            # log times need the clock even when it is not recorded
            self._timing = self.create_subscription(
                ClockMsg,
                self.clock_topic,
                with_message_info(lambda data, info: self._on_tick(_clock_ns(data))),
                CLOCK_QOS,
                raw=True,
            )
        self._discover()
        self._timer = self.create_timer(DISCOVERY_PERIOD_S, self._discover, clock=wall)
        self._flush_timer = self.create_timer(FLUSH_PERIOD_S, self.flush, clock=wall)
        self.diagnostics = Diagnostics(
            self,
            lambda: {
                'messages': self._message_count,
                **({} if self.free_mb is None else {'free disk [MB]': f'{self.free_mb:.0f}'}),
                **({'not written (write failed)': self.dropped} if self.failed else {}),
                'topics': len(self._types),
                **{f'{t} lost': n for t, n in sorted(self.lost.items())},
                **{
                    f'{t} published before it reached us': n
                    for t, n in sorted(self.before_match.items())
                },
            },
            level=lambda: ERROR if self.failed else WARN if self.low_space else OK,
            message=lambda: self.write_error or self.low_space,
        )
        self.check_free_space()
        self.get_logger().info(f'recording {self.topics} to {self._bag.mcap_path}')

    # -- public API ---------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages written to the bag so far."""
        return self._message_count

    @property
    def recorded_topics(self) -> dict[str, str]:
        """``{topic: type}`` of the topics subscribed so far."""
        return dict(self._types)

    def matched(self, topic_names: Iterable[str]) -> bool:
        """Tell whether every named topic has a subscription with a matched publisher.

        Parameters
        ----------
        topic_names : iterable of str
            Topics, resolved like the ``topics`` parameter.

        Returns
        -------
        bool
            True if each has a recorder subscription with at least one matched publisher.
        """
        for name in topic_names:
            sub = self._subs.get(self.resolve_topic_name(name))
            if sub is None or sub.get_publisher_count() < 1:
                return False
        return True

    def flush(self) -> None:
        """Complete the current chunk and, every ``METADATA_PERIOD_S``, update metadata.yaml.

        A SIGKILL then loses only what came since. A write that fails stops the recording
        (the node reports ``failed``).
        """
        now = time.monotonic()
        metadata = now - self._metadata_written >= METADATA_PERIOD_S
        if metadata:
            self.check_free_space()
        with self._lock:
            if self._bag is not None:
                self._chunk_ended = now
                if metadata:
                    self._metadata_written = now
                    for topic, n in self.lost.items():
                        self._bag.set_lost(topic, n)
                try:
                    self._bag.flush(metadata=metadata)
                except (OSError, BagError) as exc:
                    self._stop_writing(exc)

    def check_free_space(self) -> None:
        """Warn, once each time it falls under ``min_free_mb``, that the disk is filling up.

        Checked every ``METADATA_PERIOD_S`` (a statvfs: microseconds). Diagnostics say WARN
        while it stays under; a full disk then stops the recording (ERROR).
        """
        try:
            st = os.statvfs(self.bag_path)
        except OSError:
            return  # the bag's folder went away: the next write says so
        self.free_mb = st.f_bavail * st.f_frsize / 1e6
        if self.min_free_mb > 0 and self.free_mb < self.min_free_mb:
            if not self.low_space:
                self.low_space = (
                    f'{self.free_mb:.0f} MB free where {self.bag_path} is written, under '
                    f'min_free_mb {self.min_free_mb:g}: the recording stops when the disk '
                    'is full'
                )
                self.get_logger().warning(self.low_space)
        elif self.low_space:
            self.low_space = ''
            self.get_logger().info(f'{self.free_mb:.0f} MB free again where the bag is')

    def finish(self, executor) -> None:
        """After a stop signal: take what is still queued, then close the bag."""
        drain(executor, self)
        self.close_bag()

    def close_bag(self) -> None:
        """Finalize the bag (summary, metadata.yaml). Idempotent; later messages are dropped."""
        with self._lock:
            if self._early:  # no /clock ever came: log them at their reception instead
                self.get_logger().warning(
                    f'no {self.clock_topic} came: {len(self._early)} messages logged at their '
                    f'wall time of reception'
                )
                for topic, data, received in self._early:
                    self._write(topic, data, received)
                self._early.clear()
            bag, self._bag = self._bag, None
            if bag is not None:
                for topic, n in self.lost.items():
                    bag.set_lost(topic, n)
        if bag is not None:
            bag.close()
            lost = sum(self.lost.values())
            self.get_logger().info(
                f'bag closed: {bag.path} ({bag.message_count} messages; '
                + (
                    f'lost {lost}: '
                    + ', '.join(f'{t} {n}' for t, n in sorted(self.lost.items()) if n)
                    if lost
                    else 'none lost'
                )
                + ')'
            )

    def destroy_node(self) -> None:
        """Close the bag (:meth:`close_bag`), then destroy the node."""
        try:
            self.close_bag()
        finally:
            super().destroy_node()

    # -- internals ----------------------------------------------------------------------
    def _discover(self) -> None:
        for name, type_name in self.topics.new_topics():
            self._subscribe(name, type_name)

    def _qos_for(self, name: str, offers) -> QoSProfile:
        profiles = [o.qos_profile for o in offers]
        reliable = bool(profiles) and all(
            p.reliability == ReliabilityPolicy.RELIABLE for p in profiles
        )
        latched = bool(profiles) and all(
            p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles
        )
        if not reliable and any(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles):
            self.get_logger().warning(
                f'publishers on {name} mix reliable and best-effort QoS; subscribing best-effort'
            )
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=RECORD_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=(
                DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
            ),
        )

    def _subscribe(self, name: str, type_name: str) -> None:
        try:
            msg_type = import_message(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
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
                self._bag.add_topic(
                    name, type_name, qos_profiles_yaml([o.qos_profile for o in offers]), type_hash
                )
        except Exception as exc:  # e.g. .msg file not installed
            self.get_logger().error(f'cannot record {name} ({type_name}): {exc}')
            return
        qos = self._qos_for(name, offers)
        is_clock = name == self.clock_topic

        def on_message(data: bytes, info: dict, _topic: str = name) -> None:
            self._on_message(_topic, data, info, is_clock)

        self.lost.setdefault(name, 0)
        self._subs[name] = self.create_subscription(
            msg_type, name, with_message_info(on_message), qos, raw=True
        )
        self._types[name] = type_name
        self.get_logger().info(
            f'recording {name} [{type_name}] ({qos.reliability.name.lower()}, '
            f'{qos.durability.name.lower()}, depth {qos.depth})'
        )

    def _count_gap(self, topic: str, seq: int | None) -> None:
        """Count the messages of the topic's writer that never reached us (a number gap).

        Numbers that do not follow on are told apart by the writers the graph shows
        (:meth:`_writers`): a writer never seen before is a new one (a restarted node,
        whose numbers start again: :meth:`_first_from_writer`), not a loss; with several
        known writers their numbers interleave, so gaps are not counted; a gap in the
        only writer's numbers is a loss.
        """
        if seq is None:
            return
        last = self._sequences.get(topic)
        self._sequences[topic] = seq
        if (last is not None and seq == last + 1) or topic in self._several_writers:
            return
        fresh, writers = self._writers(topic)
        if fresh or last is None:
            self._first_from_writer(topic, seq, new=last is not None, writers=writers)
        elif writers > 1:
            self._several_writers.add(topic)  # (e.g. diagnostics: every node writes it)
        elif seq <= last:
            self._first_from_writer(topic, seq, new=True, writers=writers)
        else:
            self.lost[topic] += seq - last - 1
            self._log.warn(
                f'lost:{topic}',
                f'{topic}: {seq - last - 1} message(s) lost before '
                f'reaching the recorder; {self.lost[topic]} so far',
            )

    def _writers(self, topic: str) -> tuple[bool, int]:
        """Return whether the topic has a writer never seen before, and how many it has.

        By the writers' GIDs: a SIGKILLed node's writer stays in the graph for its Fast
        DDS lease (20 s by default), so a node restarted within it makes two writers, of
        which one is new. (Counting them alone hid the 2452 samples a restarted plant
        published before it reached the recorder, and `metrics` analysed a timeline that
        seemed to start 2.45 s late.)
        """
        gids = {bytes(i.endpoint_gid) for i in self.get_publishers_info_by_topic(topic)}
        seen = self._writer_gids.setdefault(topic, set())
        fresh = bool(gids - seen)
        seen |= gids
        return fresh, len(gids)

    def _first_from_writer(self, topic: str, seq: int, new: bool, writers: int) -> None:
        """Say that a writer's first sample to reach us was its number ``seq``.

        The writer (the topic's first, or a new one: a restarted node) published
        ``seq - 1`` samples before DDS delivered to us, which the bag cannot have:
        counted in ``before_match`` and logged, so a gap in the bag is never silent
        (when it happens: docs/notes/nodes.md). Of a topic's first sample with several
        writers (numbers interleave), nothing is said.
        """
        if seq <= 1 or (not new and writers > 1):
            return
        self.before_match[topic] = self.before_match.get(topic, 0) + seq - 1
        text = (
            f'{topic}: the first sample from {"a new" if new else "its"} publisher was '
            f'its number {seq}: the {seq - 1} it published before they reached this '
            f'recorder are not in the bag'
        )
        if new:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _on_message(self, topic: str, data: bytes, info: dict, is_clock: bool) -> None:
        self._count_gap(topic, info.get('publication_sequence_number'))
        received = info.get('received_timestamp') or time.time_ns()
        with self._lock:
            if self._bag is None:
                self.dropped += self.failed
                return
            if not self.sim_time:
                self._write(topic, data, received)
                return
            if is_clock:
                self._tick_locked(_clock_ns(data))
            if self._sim_now is None:
                if len(self._early) < EARLY_LIMIT:
                    self._early.append((topic, data, received))
                else:
                    self.lost[topic] += 1
                return
            self._write(topic, data, self._sim_now)

    def _on_tick(self, ns: int) -> None:
        with self._lock:
            if self._bag is not None:
                self._tick_locked(ns)

    def _tick_locked(self, ns: int) -> None:
        """Make the sim time ``ns``; what waited for the first /clock is logged at it."""
        self._sim_now = ns
        self.set_sim_time(ns)
        if self._early:
            for topic, data, _ in self._early:
                self._write(topic, data, ns)
            self._early.clear()

    def _write(self, topic: str, data: bytes, log_time: int) -> None:
        if self._bag is not None:
            try:
                self._bag.write(topic, data, log_time)
                # the deadline is kept here too: on a loaded machine the flush timer
                # fires late while the executor works through a backlog of messages
                # (issue 25 lost 0.725 s to a SIGKILL), but the backlog passes here
                now = time.monotonic()
                if now - self._chunk_ended >= FLUSH_PERIOD_S:
                    self._chunk_ended = now
                    self._bag.flush(metadata=False)
            except (OSError, BagError) as exc:
                self._stop_writing(exc)
            else:
                self._message_count += 1
                return
        self.dropped += 1

    def _stop_writing(self, exc: Exception) -> None:
        """Stop recording after a failed write (ENOSPC: a full disk).

        Keep what the bag has, say so once, ERROR on diagnostics, and set ``failed`` so
        the executable stops non-zero and a scenario run fails (issue 25). The caller
        holds the lock.
        """
        bag, self._bag = self._bag, None
        bag.abandon()
        reason = str(exc) if isinstance(exc, BagError) else os_error_text(exc)
        self.failed, self.write_error = True, f'recording stopped: {reason}'
        self.get_logger().error(
            f'{reason}: recording stopped; {bag.path} keeps the {bag.message_count} '
            f'messages up to its last complete chunk (read it as it is, or finish it with '
            f'`aeropend reindex`)'
        )


def _clock_ns(data: bytes) -> int:
    """Return the time [ns] in a serialized rosgraph_msgs/Clock.

    CDR: a 4-byte header (its second byte says the byte order), int32 sec, uint32 nanosec.
    """
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec * NS_PER_S + nanosec


def drain(executor, node: Recorder, quiet: float = 0.2, limit: float = 1.5) -> None:
    """Take what is still queued after a stop signal.

    Spin until nothing new came for ``quiet`` seconds (at most ``limit``), so a stop
    right after the last sample was published does not lose it.

    Parameters
    ----------
    executor : rclpy.executors.Executor
        The executor the recorder is in.
    node : Recorder
        The recorder; its ``message_count`` says whether something came.
    quiet, limit : float
        Wall seconds.
    """
    t_end = time.monotonic() + limit
    count, t_count = node.message_count, time.monotonic()
    while (
        executor.context.ok() and time.monotonic() < t_end and time.monotonic() - t_count < quiet
    ):
        executor.spin_once(timeout_sec=0.02)
        if node.message_count != count:
            count, t_count = node.message_count, time.monotonic()


def main(args: list[str] | None = None) -> int:
    """Record until SIGINT/SIGTERM, then drain and finalize the bag.

    Returns
    -------
    int
        The exit code: 0; 1 if a write failed; 2, with a one-line error, for a bad
        ``bag_dir`` or parameter.
    """
    return node_main(Recorder, args)


if __name__ == '__main__':
    sys.exit(main())
