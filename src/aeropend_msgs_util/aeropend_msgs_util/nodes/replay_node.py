"""replay: publish a recorded bag's messages with their recorded timing.

Like ``ros2 bag play`` for the options that matter here: ``rate`` (time factor),
``loop``, ``topics`` (a selection; empty = all), ``start_offset`` (seconds into the bag).
The exact recorded wire bytes are published (no decode/re-encode), on the recorded
topic names, with each topic's recorded type and reliability/durability. The bag's clock
(its ``rosgraph_msgs/Clock`` topic: ``/clock``, or ``/<ns>/clock`` for a scenario's run,
which keeps its clock in its namespace) is replayed as recorded; a bag without one gets
/clock generated from the log times (``publish_clock``), so sim-time nodes follow the bag
either way (remapped ``-r /clock:=/<ns>/clock`` for a scenario's bag).

A missing, truncated, non-MCAP bag, or a selection naming a topic the bag lacks, is a
clear error naming the file, before anything is published. At the end (without loop)
the node reports ``finished`` and its executable exits.
"""

from __future__ import annotations

import importlib
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from ..bag import BagError, BagReader
from ..runtime.messages import clock
from ..runtime.params import ParameterError, Spec, ValidatedParameters
from ..runtime.spin import node_main

CLOCK_TOPIC = '/clock'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'


def clock_topics(types: dict[str, str]) -> list[str]:
    """Return the topics of a bag (``{topic: type}``) that carry its clock, sorted."""
    return sorted(t for t, ty in types.items() if ty == CLOCK_TYPE)


def message_class(type_name: str):
    """Import the generated Python message class of ``'pkg/msg/Type'``."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _qos(offers: list) -> QoSProfile:
    """Reliable unless the recording says best-effort; latched if it was latched."""
    reliable = all(o.get('reliability', 'reliable') != 'best_effort' for o in offers)
    latched = bool(offers) and all(o.get('durability') == 'transient_local' for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1000,
        reliability=(ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE),
    )


#: log time going back by more than this [ns], in the order recorded, is a new run (a
#: sim-time recorder logs at the plant's clock, which a restarted plant starts again at
#: 0); the order recorded is otherwise the log times' within milliseconds (arrival)
RESTART_BACK_NS = 500_000_000


def log_time_restarts(log_times_ns: list[int]) -> int:
    """Count the times log time goes back by over ``RESTART_BACK_NS``, in recorded order."""
    newest, restarts = None, 0
    for t in log_times_ns:
        if newest is not None and t < newest - RESTART_BACK_NS:
            restarts, newest = restarts + 1, t
        else:
            newest = t if newest is None else max(newest, t)
    return restarts


def load_messages(bag: str, topics: list[str], start_offset: float, warn=None):
    """Load and check the messages of a bag to replay.

    Every replayed topic must be ROS 2 data of an installed type. An unfinished bag (a
    killed recorder) is replayed from its complete chunks, and ``warn`` gets its
    one-line warning; so does a bag whose log times went back (:func:`log_time_restarts`:
    a plant restarted under a sim-time recorder), whose runs a replay by log time
    interleaves.

    Parameters
    ----------
    bag : str
        The bag folder or ``.mcap`` file.
    topics : list of str
        The topics to replay; empty: all.
    start_offset : float
        Seconds after the bag's start (over all its topics, as ``ros2 bag play``).
    warn : callable, optional
        Called with the warning of an unfinished bag.

    Returns
    -------
    types : dict
        ``{topic: type}`` of the replayed topics.
    qos : dict
        ``{topic: offered QoS profiles}`` from metadata.yaml (``[]`` without).
    messages : list of tuple
        ``(t_rel_ns, topic, raw CDR bytes)`` in log-time order, from the start offset.
    t0 : int
        The log time (ns) that ``t_rel_ns`` counts from.

    Raises
    ------
    BagError
        A missing or bad bag, a missing or non-ROS 2 topic, a type not installed, no
        messages, or an offset past the end (naming the file, before anything is
        published).
    """
    with BagReader(bag) as reader:
        if reader.warning and warn is not None:
            warn(reader.warning)
        available = reader.topics()
        if topics:
            reader.require_topics(topics)
            available = {t: available[t] for t in topics}
        reader.require_ros2(available)
        for topic, type_name in available.items():
            try:
                message_class(type_name)
            except (ImportError, AttributeError) as exc:
                raise BagError(
                    f'{bag}: cannot replay {topic}: type {type_name} is not installed ({exc})'
                ) from None
        qos = {}
        for entry in (reader.metadata or {}).get('topics_with_message_count', []):
            meta = entry.get('topic_metadata', {})
            profiles = meta.get('offered_qos_profiles')
            qos[meta.get('name')] = profiles if isinstance(profiles, list) else []
        messages = [
            (m.log_time_ns, m.topic, m.data)
            for m in reader.messages(list(available), recorded_order=True)
        ]
        start = reader.start_time_ns()
    restarts = log_time_restarts([t for t, _, _ in messages])
    if restarts and warn is not None:
        warn(
            f'{bag}: its log times go back {restarts} time(s) by over '
            f'{RESTART_BACK_NS / 1e9:g} s (a plant restarted while the recorder ran at sim '
            f'time): replayed by log time, as ros2 bag play does, its runs interleave'
        )
    messages.sort(key=lambda m: m[0])  # log-time order (stable: ties keep the written one)
    if not messages:
        raise BagError(f'{bag}: no messages to replay on {sorted(available)}')
    # As ros2 bag play: the offset and the replayed timing count from the bag's start over
    # all its topics, not from the first message of the selection.
    t0 = start + int(round(start_offset * 1e9))
    messages = [(t - t0, topic, data) for t, topic, data in messages if t >= t0]
    if not messages:
        raise BagError(f'{bag}: start_offset {start_offset} s is past the end of the bag')
    return available, qos, messages, t0


class Replayer(ValidatedParameters, Node):
    """The replay node: publishes a bag's messages with their recorded timing.

    An embedding program (:func:`~aeropend_msgs_util.nodes.replay.replay`) may set
    ``hold`` to pause it and ``max_batch`` to cap the messages published per tick.
    """

    exit_when_finished = True

    def __init__(self, **kwargs):
        super().__init__('replay', **kwargs)
        p = self.declare_validated(
            [
                Spec(
                    'bag',
                    '',
                    'bag folder or .mcap file to replay',
                    read_only=True,
                    check=lambda v: None if v else "'bag' is required",
                ),
                Spec(
                    'rate',
                    1.0,
                    'time factor (2 = twice as fast)',
                    min=1e-3,
                    max=1e4,
                    read_only=True,
                ),
                Spec('loop', False, 'start over at the end', read_only=True),
                Spec('topics', [''], 'topics to replay; [""] = all', read_only=True),
                Spec(
                    'start_offset',
                    0.0,
                    'seconds into the bag to start at',
                    min=0.0,
                    max=1e7,
                    read_only=True,
                ),
                Spec(
                    'publish_clock',
                    True,
                    'generate /clock from log times when the bag has '
                    'none (and /clock is not excluded by topics)',
                    read_only=True,
                ),
                Spec(
                    'wait_for_subscribers',
                    0.0,
                    'wait up to this many wall seconds for a '
                    'subscriber on every topic before starting; 0 = start at once',
                    min=0.0,
                    max=3600.0,
                    read_only=True,
                ),
            ]
        )
        selection = [t for t in p['topics'] if t]
        try:
            self.types, qos, self.messages, self.bag_t0 = load_messages(
                p['bag'], selection, p['start_offset'], warn=self.get_logger().warning
            )
        except BagError as exc:
            raise ParameterError(str(exc)) from None
        self.rate, self.loop = p['rate'], p['loop']
        self.publishers_ = {
            t: self.create_publisher(message_class(ty), t, _qos(qos.get(t, [])))
            for t, ty in self.types.items()
        }
        self.generate_clock = (
            p['publish_clock']
            and not clock_topics(self.types)
            and (not selection or CLOCK_TOPIC in selection)
        )
        if self.generate_clock:
            self.clock_pub = self.create_publisher(ClockMsg, CLOCK_TOPIC, 10)
        self.index = 0
        self.published = 0
        self.published_on = {t: 0 for t in self.types}
        self.max_batch = 1 << 30  # messages per tick; an embedding recorder may lower it
        self.finished = False
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.t_start = None
        self.t_created = time.monotonic()
        self.t_end = None
        self.wait = p['wait_for_subscribers']
        self.hold = False  # an embedding program may hold the replay (for its recorder)
        self._held_since = None
        self.clock_published = 0
        self.create_timer(0.001, self._tick, clock=self.wall)
        self.get_logger().info(
            f'replaying {len(self.messages)} messages on {sorted(self.types)} from '
            f'{p["bag"]} at rate {self.rate:g}{" (loop)" if self.loop else ""}'
        )

    def wait_for_subscribers(self, count: int = 1) -> bool:
        """Tell whether every replayed topic has ``count`` matched subscriptions."""
        return all(p.get_subscription_count() >= count for p in self.publishers_.values())

    def _tick(self) -> None:
        if self.finished:
            return
        now = time.monotonic_ns()
        if self.t_end is not None:
            # Linger half a second so that reliable samples reach their readers before
            # the publishers are destroyed.
            if now - self.t_end > 500_000_000:
                self.finished = True
                self.get_logger().info(f'replay finished: {self.published} messages')
            return
        if self.hold:
            if self.t_start is not None and self._held_since is None:
                self._held_since = now
            return
        if self._held_since is not None:
            # resume where we paused: the recorded spacing of messages is kept
            self.t_start += now - self._held_since
            self._held_since = None
        if self.t_start is None:
            if (
                self.wait
                and not self.wait_for_subscribers()
                and time.monotonic() - self.t_created < self.wait
            ):
                return
            self.t_start = now
        due = (now - self.t_start) * self.rate
        batch = 0
        while (
            self.index < len(self.messages)
            and self.messages[self.index][0] <= due
            and batch < self.max_batch
        ):
            batch += 1
            t_rel, topic, data = self.messages[self.index]
            if self.generate_clock:
                self.clock_pub.publish(clock(self.bag_t0 + t_rel))
                self.clock_published += 1
            self.publishers_[topic].publish(data)
            self.published += 1
            self.published_on[topic] += 1
            self.index += 1
        if self.index >= len(self.messages):
            if self.loop:
                self.index, self.t_start = 0, now
            else:
                self.t_end = now


def main(args=None):
    """Run the replay node (the ``replay`` executable)."""
    return node_main(Replayer, args)


if __name__ == '__main__':
    main()
