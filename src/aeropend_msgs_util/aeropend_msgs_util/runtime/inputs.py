"""Guarded inputs: subscriptions whose samples reach the node only once they pass checks.

A :class:`GuardedInput` applies the stream's checks of ``streams`` (one writer, plausible
value, stamp in line); each refusal is counted and said, and leaves the node's state as it
was. Inputs are raw subscriptions, read straight from the CDR bytes, with the message info
(publication sequence number, source timestamp) that the checks need, taken through
:func:`with_message_info` so that every executor calls them right.

Every input also counts the samples that reached it late (``arrived over N ms late``, wall
time from the writer's publication, for N in ``LAG_BOUNDS_MS``): a node the machine held
up shows there, whatever it then made of the sample; a by-hand run's headroom reads it
(``aeropend_bringup.byhand.RunHeadroom``).

A jump in an input's stamps is corroborated by another stream of the node that follows
the same clock (``clock_ns``; :func:`corroborate`). Nodes follow sim time from their own
inputs (:func:`follow_sim_time`), not from rclpy's TimeSource. Figures and the reasons for
these choices: docs/notes/node-runtime.md.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from typing import Any

from ..streams import DUPLICATE, HELD, NEW_TIMELINE, RETRACT, StampTimeline, Tally, WriterTracker
from .status import Throttle

#: arrival lags counted per input [ms], each lag in every bound it is over: from the
#: motor's watchdog (50 ms: a controller held up longer leaves the motors off) up
LAG_BOUNDS_MS = (50, 100, 200, 500)
_LAG_MIN_NS = LAG_BOUNDS_MS[0] * 1_000_000

_TWO_ARGUMENTS = inspect.Signature(
    [
        inspect.Parameter('msg', inspect.Parameter.POSITIONAL_ONLY),
        inspect.Parameter('info', inspect.Parameter.POSITIONAL_ONLY),
    ]
)


def count_lag(tally: Tally, lag_ns: int, reason: str) -> None:
    """Count a lag under ``reason.format(bound)`` for every bound of ``LAG_BOUNDS_MS`` over.

    A plant that caught up after a stall counts its own lags the same way.

    Parameters
    ----------
    tally : Tally
        Where the counts go.
    lag_ns : int
        The lag [ns].
    reason : str
        A format string with one ``{}`` for the bound [ms].
    """
    for ms in LAG_BOUNDS_MS:
        if lag_ns > ms * 1_000_000:
            tally.add(reason.format(ms))


class with_message_info:
    """Wrap a subscription callback ``fn(msg, info)`` so that every rclpy executor calls it.

    rclpy sees two required arguments (so it passes the message info), and the call
    accepts both ``(msg, info)`` and the single ``((msg, info),)`` of rclpy 7.1.6's
    EventsExecutor.
    """

    __signature__ = _TWO_ARGUMENTS

    def __init__(self, fn: Callable[[Any, dict], None]) -> None:
        self.fn = fn

    def __call__(self, *args) -> None:
        """Call ``fn(msg, info)`` with the arguments in either form."""
        msg, info = args if len(args) == 2 else args[0]
        self.fn(msg, info)


class GuardedInput:
    """One input stream of a node, checked sample by sample.

    Parameters
    ----------
    node : rclpy.node.Node
    msg_type, topic, qos
        What to subscribe to (raw: the callbacks see the CDR bytes).
    read : callable
        ``read(data) -> (stamp_ns, value, reason)``: the sample's stamp and value, or a
        reason (a string) why it is implausible.
    on_sample : callable
        ``on_sample(stamp_ns, value)`` for every admitted sample, in order.
    on_new_timeline : callable, optional
        Called before the first sample of a confirmed new timeline (time went back): the
        node starts over.
    on_retract : callable, optional
        ``on_retract(stamp_ns)``: the admitted sample of that stamp was a lone early one
        (the stream's next sample came behind it, on its grid): the node drops it if it
        still can (a lockstep controller's pending sample).
    clock_ns : callable, optional
        Times to corroborate a jump with (a list: the newest stamps of streams that follow
        the same clock, or the node's clock), or None.
    ordered : bool
        Apply the stamp policy (False: the node judges stamps itself, e.g. the plant,
        which knows the time).
    deadline_s : float, optional
        Realtime: take everything already queued at each callback, and drop (counted as
        ``dropped (late)``) the samples older than this on arrival that have a newer one
        behind them: answering those would only delay the one that matters. None hands
        every sample to the node (lockstep).
    name : str
        How the stream is named in logs and counters (default: the topic).
    """

    def __init__(
        self,
        node,
        msg_type,
        topic: str,
        qos,
        *,
        read: Callable[[bytes], tuple[int, Any, str | None]],
        on_sample: Callable[[int, Any], None],
        on_new_timeline: Callable[[int], None] = lambda stamp: None,
        on_retract: Callable[[int], None] = lambda stamp: None,
        clock_ns: Callable[[], int | None] | None = None,
        ordered: bool = True,
        deadline_s: float | None = None,
        name: str | None = None,
        writer_handover_s: float = 0.1,
        confirm: int = 3,
    ) -> None:
        self.node, self.msg_type = node, msg_type
        self.read, self.on_sample, self.on_new_timeline = read, on_sample, on_new_timeline
        self.on_retract = on_retract
        self.clock_ns, self.ordered = clock_ns, ordered
        self.deadline_ns = None if deadline_s is None else int(deadline_s * 1e9)
        self.timeline = StampTimeline(confirm=confirm)
        self.writer = WriterTracker(handover_s=writer_handover_s)
        self.tally = Tally()
        self.lags = Tally()  # samples that arrived late, by bound (not refusals)
        self.admitted = 0
        self.newest_seen: int | None = None  # newest plausible stamp, held or admitted
        self.peers: list[GuardedInput] = []
        self._started_over = False
        self.log = Throttle(node.get_logger())
        self.sub = node.create_subscription(
            msg_type, topic, with_message_info(self._on_message), qos, raw=True
        )
        self.name = name or self.sub.topic_name

    # -- counters -------------------------------------------------------------------------
    @property
    def lost(self) -> int:
        """Samples of the followed writer that never reached us (sequence gaps)."""
        return self.writer.lost

    def counters(self) -> dict[str, int]:
        """Return the input's counters for diagnostics, each named after the stream.

        Refusals by reason, late arrivals by bound, the samples admitted, and the
        samples lost if there were any.
        """
        out = {f'{self.name} {k}': v for k, v in self.tally.as_dict().items()}
        out.update({f'{self.name} {k}': v for k, v in self.lags.as_dict().items()})
        out[f'{self.name} admitted'] = self.admitted
        if self.writer.lost:
            out[f'{self.name} lost'] = self.writer.lost
        return out

    def refuse(self, reason: str, detail: str, n: int = 1) -> None:
        """Count ``n`` refused samples under ``reason`` and say so (throttled)."""
        self.tally.add(reason, n)
        self.log.warn(
            f'{self.name}:{reason}',
            f'{self.name}: sample refused ({reason}): {detail}; {self.tally[reason]} so far',
        )

    # -- the stream -----------------------------------------------------------------------
    def _on_message(self, data: bytes, info: dict) -> None:
        if self.deadline_ns is None:
            self._admit(data, info, deliver=True)
        else:
            self._take_queue(data, info)
        for peer in self.peers:
            if peer.timeline.held:
                peer.recheck()

    def _take_queue(self, data: bytes, info: dict) -> None:
        """Take everything already waiting, check it, deliver what is still current.

        Realtime: every sample goes through the checks (counts and timeline stay right);
        late samples with a newer one behind them are dropped.
        """
        batch = [(data, info)]
        while True:
            taken = self.sub.handle.take_message(self.msg_type, True)
            if taken is None:
                break
            batch.append(taken)
        now = time.time_ns()
        admitted = []
        for d, i in batch:
            self._started_over = False
            samples = self._admit(d, i, deliver=False)
            if self._started_over:  # the node started over: what came before is the past
                self.tally.add('dropped (late)', len(admitted))
                admitted.clear()
            for sample in samples:
                admitted.append((sample, now - (i.get('source_timestamp') or now)))
        for n, (sample, age) in enumerate(admitted):
            if age > self.deadline_ns and n + 1 < len(admitted):
                self.tally.add('dropped (late)')
            else:
                self.on_sample(*sample)

    def _admit(self, data: bytes, info: dict, deliver: bool) -> list[tuple[int, Any]]:
        """Check one message and return the samples it admits.

        They are also delivered to ``on_sample`` at once unless ``deliver`` is False.
        """
        sent = info.get('source_timestamp') if info else None
        lag = time.time_ns() - sent if sent else 0
        if lag > _LAG_MIN_NS:
            count_lag(self.lags, lag, 'arrived over {} ms late')
        seq = info.get('publication_sequence_number') if info else None
        if not self.writer.admit(
            seq, time.monotonic(), self.sub.get_publisher_count, sent * 1e-9 if sent else None
        ):
            self.refuse(
                'second writer',
                f'{self.sub.get_publisher_count()} writers on '
                f'{self.sub.topic_name}; following the first one',
            )
            return []
        stamp, value, reason = self.read(data)
        if reason is not None:
            self.refuse('implausible', reason)
            return []
        self.newest_seen = stamp
        if not self.ordered:
            self.admitted += 1
            if deliver:
                self.on_sample(stamp, value)
            return [(stamp, value)]
        before = self.timeline.last
        admission = self.timeline.admit(stamp, value, self.clock_ns)
        return self._judge(admission, [(stamp, value)], before, deliver)

    def _clock(self) -> int | None:
        return self.clock_ns() if self.clock_ns is not None else None

    def recheck(self) -> list[tuple[int, Any]]:
        """Judge a held jump again against the (moved) corroborating time.

        Returns
        -------
        list of (int, object)
            The samples it admitted (and delivered), if any.
        """
        clock = self._clock()
        if clock is None:
            return []
        before = self.timeline.last
        admission = self.timeline.recheck(clock)
        return self._judge(admission, [], before, True) if admission is not None else []

    def _judge(self, admission, this: list, before: int | None, deliver: bool) -> list:
        if admission.refused:
            self.refuse(
                'stamp out of line',
                f'{admission.refused} held sample(s) of a '
                f'false jump refused: the timeline goes on',
                admission.refused,
            )
        if admission.verdict == RETRACT:
            self.refuse(
                'stamp out of line',
                f'sample at {admission.retracted / 1e9:.9g} s was ahead of the stream, whose '
                f'next sample came behind it at {this[0][0] / 1e9:.9g} s: the stream goes on',
            )
            self.admitted -= 1
            self.on_retract(admission.retracted)
        if admission.verdict == DUPLICATE:
            self.tally.add('duplicate')
            return []
        if admission.verdict == HELD:
            held = self.timeline.held[-1][0]
            self.log.warn(
                f'{self.name}:held',
                f'{self.name}: stamp {held / 1e9:.9g} s is out of line with '
                f'{before / 1e9:.9g} s: held until the clock or '
                f'{self.timeline.confirm} samples confirm it',
            )
            return []
        samples = admission.released or this
        if admission.verdict == NEW_TIMELINE:
            self.node.get_logger().warning(
                f'{self.name}: new timeline from t = {samples[0][0] / 1e9:.9g} s (the '
                f'stream was at {before / 1e9:.9g} s): starting over'
            )
            self._started_over = True
            self.on_new_timeline(samples[0][0])
        self.admitted += len(samples)
        if deliver:
            for sample in samples:
                self.on_sample(*sample)
        return samples


def newest_stamps(*inputs: GuardedInput) -> Callable[[], list[int]]:
    """Make a ``clock_ns`` for :class:`GuardedInput` from the newest stamps of ``inputs``.

    Only the inputs that have had a sample count: one that has had none yet (say an
    encoder that a stray torque command came before) says nothing.
    """
    return lambda: [i.newest_seen for i in inputs if i.newest_seen is not None]


def corroborate(*inputs: GuardedInput) -> None:
    """Make each input's jumps corroborated by the newest stamps of the others.

    The inputs follow the same clock (the plant's): one of them near the jump is enough,
    and a silent one must not veto it. A held jump is judged again when the others move
    (they become its ``peers``).
    """
    for i in inputs:
        others = [o for o in inputs if o is not i]
        i.peers = i.peers + others
        i.clock_ns = newest_stamps(*others)


class SimTime:
    """Set a node's ROS clock from the sim time it reads from its own inputs.

    This replaces rclpy's TimeSource, which is detached from the node (why:
    docs/notes/node-runtime.md). The clock moves in steps of ``resolution_ns`` (setting
    it costs about 3 µs, and only diagnostics and logs read it), and at once when time
    goes back. Without ``use_sim_time`` the clock stays wall time and a call does nothing.
    """

    def __init__(self, node, resolution_ns: int = 10_000_000) -> None:
        self.active = bool(node.get_parameter('use_sim_time').value)
        self.resolution_ns = resolution_ns
        self.applied: int | None = None
        if self.active:
            node._time_source.detach_node()  # (rclpy has no public switch for it)
            self.clock = node.get_clock()

    def __call__(self, ns: int) -> None:
        """Make the sim time ``ns`` (applied once it is a step on, or at once if it went back)."""
        applied = self.applied
        if not self.active or (applied is not None and 0 <= ns - applied < self.resolution_ns):
            return
        from rclpy.clock_type import ClockType
        from rclpy.time import Time

        self.applied = ns
        self.clock.set_ros_time_override(Time(nanoseconds=ns, clock_type=ClockType.ROS_TIME))


def follow_sim_time(node) -> SimTime:
    """Make the node's ROS clock follow the sim time given to the returned setter."""
    return SimTime(node)
