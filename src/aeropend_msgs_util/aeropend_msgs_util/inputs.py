"""Guarded inputs: a subscription whose samples reach the node only once they passed the
stream's checks (one writer, plausible value, stamp in line: see ``streams``), each refusal
counted and said, the node's state untouched by it.

Message info (the DDS publication sequence number that tells writers apart, and the
source timestamp) comes through :func:`with_message_info`: rclpy 7.1.6's EventsExecutor
calls a callback that takes message info with one argument, the ``(message, info)``
tuple, where the other executors pass two; a plain two-argument callback then fails
with "SystemError: null argument to internal routine" (what looked like raw
subscriptions crashing it).
"""

from __future__ import annotations

import inspect
import time
from typing import Any, Callable, Optional

from .status import Throttle
from .streams import DUPLICATE, HELD, NEW_TIMELINE, StampTimeline, Tally, WriterTracker

_TWO_ARGUMENTS = inspect.Signature([
    inspect.Parameter('msg', inspect.Parameter.POSITIONAL_ONLY),
    inspect.Parameter('info', inspect.Parameter.POSITIONAL_ONLY)])


class with_message_info:
    """A subscription callback ``fn(msg, info)`` that every rclpy executor calls right:
    rclpy sees two required arguments (so it takes the message info), and the call
    accepts both ``(msg, info)`` and the EventsExecutor's single ``((msg, info),)``."""

    __signature__ = _TWO_ARGUMENTS

    def __init__(self, fn: Callable[[Any, dict], None]) -> None:
        self.fn = fn

    def __call__(self, *args) -> None:
        msg, info = args if len(args) == 2 else args[0]
        self.fn(msg, info)


class GuardedInput:
    """One input stream of a node, checked sample by sample.

    Parameters
    ----------
    node : rclpy.node.Node
    msg_type, topic, qos
        What to subscribe to.
    read : callable
        ``read(msg) -> (stamp_ns, value, reason)``: the sample's stamp and value, or a
        reason (a string) why it is implausible.
    on_sample : callable
        ``on_sample(stamp_ns, value)`` for every admitted sample, in order.
    on_new_timeline : callable, optional
        Called before the first sample of a confirmed new timeline (time went back or
        jumped): the node starts over.
    clock_ns : callable, optional
        The node's clock (sim time) to corroborate a new timeline, or None.
    ordered : bool
        Apply the stamp policy (False: the node judges stamps itself, e.g. the plant,
        which knows the time).
    latest_only : bool
        Take everything already queued at each callback and hand only the newest admitted
        sample to the node (realtime: answering a sample when a newer one is waiting is
        wasted); the others are counted as ``dropped (newer sample waiting)``.
    name : str
        How the stream is named in logs and counters (default: the topic).
    """

    def __init__(self, node, msg_type, topic: str, qos, *,
                 read: Callable[[Any], tuple[int, Any, Optional[str]]],
                 on_sample: Callable[[int, Any], None],
                 on_new_timeline: Callable[[int], None] = lambda stamp: None,
                 clock_ns: Optional[Callable[[], int]] = None,
                 ordered: bool = True, latest_only: bool = False, name: Optional[str] = None,
                 writer_handover_s: float = 0.1, confirm: int = 3) -> None:
        self.node, self.msg_type = node, msg_type
        self.read, self.on_sample, self.on_new_timeline = read, on_sample, on_new_timeline
        self.clock_ns, self.ordered, self.latest_only = clock_ns, ordered, latest_only
        self.timeline = StampTimeline(confirm=confirm)
        self.writer = WriterTracker(handover_s=writer_handover_s)
        self.tally = Tally()
        self.admitted = 0
        self.log = Throttle(node.get_logger())
        self.sub = node.create_subscription(msg_type, topic, with_message_info(self._on_message),
                                            qos)
        self.name = name or self.sub.topic_name

    # -- counters -------------------------------------------------------------------------
    @property
    def lost(self) -> int:
        """Samples of the followed writer that never reached us (sequence gaps)."""
        return self.writer.lost

    def counters(self) -> dict[str, int]:
        out = {f'{self.name} {k}': v for k, v in self.tally.as_dict().items()}
        out[f'{self.name} admitted'] = self.admitted
        if self.writer.lost:
            out[f'{self.name} lost'] = self.writer.lost
        return out

    def refuse(self, reason: str, detail: str, n: int = 1) -> None:
        """Count ``n`` refused samples under ``reason`` and say so (throttled)."""
        self.tally.add(reason, n)
        self.log.warn(f'{self.name}:{reason}',
                      f'{self.name}: sample refused ({reason}): {detail}; '
                      f'{self.tally[reason]} so far')

    # -- the stream -----------------------------------------------------------------------
    def _on_message(self, msg, info: dict) -> None:
        if not self.latest_only:
            self._admit(msg, info, deliver=True)
            return
        # Everything already waiting goes through the checks (counts and timeline stay
        # right), but only the newest admitted sample is answered.
        batch = [(msg, info)]
        while True:
            taken = self.sub.handle.take_message(self.msg_type, self.sub.raw)
            if taken is None:
                break
            batch.append(taken)
        admitted = []
        for m, i in batch:
            admitted += self._admit(m, i, deliver=False)
        if admitted:
            self.tally.add('dropped (newer sample waiting)', len(admitted) - 1)
            self.on_sample(*admitted[-1])

    def _admit(self, msg, info: dict, deliver: bool) -> list[tuple[int, Any]]:
        """Checks one message; returns the samples it admits (delivered at once unless
        ``deliver`` is False)."""
        seq = info.get('publication_sequence_number') if info else None
        if not self.writer.admit(seq, time.monotonic(), self.sub.get_publisher_count):
            self.refuse('second writer', f'{self.sub.get_publisher_count()} writers on '
                        f'{self.sub.topic_name}; following the first one')
            return []
        stamp, value, reason = self.read(msg)
        if reason is not None:
            self.refuse('implausible', reason)
            return []
        if not self.ordered:
            self.admitted += 1
            if deliver:
                self.on_sample(stamp, value)
            return [(stamp, value)]
        before = self.timeline.last
        admission = self.timeline.admit(stamp, value, self._clock())
        return self._judge(admission, [(stamp, value)], before, deliver)

    def _clock(self) -> Optional[int]:
        return self.clock_ns() if self.clock_ns is not None else None

    def recheck(self, clock_ns: int, deliver: bool = True) -> list[tuple[int, Any]]:
        """After a jump of the node's clock: a held timeline it now corroborates."""
        before = self.timeline.last
        admission = self.timeline.recheck(clock_ns)
        return self._judge(admission, [], before, deliver) if admission is not None else []

    def _judge(self, admission, this: list, before: Optional[int], deliver: bool) -> list:
        if admission.refused:
            self.refuse('stamp out of line', f'{admission.refused} held sample(s) of a '
                        f'false new timeline refused: the old one goes on', admission.refused)
        if admission.verdict == DUPLICATE:
            self.tally.add('duplicate')
            return []
        if admission.verdict == HELD:
            held = self.timeline.held[-1][0]
            self.log.warn(f'{self.name}:held',
                          f'{self.name}: stamp {held / 1e9:.9g} s is out of line with '
                          f'{before / 1e9:.9g} s: held until the clock or '
                          f'{self.timeline.confirm} samples confirm it')
            return []
        samples = admission.released or this
        if admission.verdict == NEW_TIMELINE:
            self.node.get_logger().warning(
                f'{self.name}: new timeline from t = {samples[0][0] / 1e9:.9g} s (the '
                f'stream was at {before / 1e9:.9g} s): starting over')
            self.on_new_timeline(samples[0][0])
        self.admitted += len(samples)
        if deliver:
            for sample in samples:
                self.on_sample(*sample)
        return samples


def sim_clock_ns(node) -> Optional[int]:
    """The node's sim time (to corroborate a new timeline), or None without sim time."""
    if not node.get_parameter('use_sim_time').value:
        return None
    return node.get_clock().now().nanoseconds


def recheck_on_clock_jumps(node, inputs: list[GuardedInput], min_forward_ns: int = 10_000_000):
    """Re-judge what the inputs hold whenever the node's clock jumps back (or forward by
    more than ``min_forward_ns``: a skip, not the ticks of a running plant): a restarted
    plant's /clock may confirm a jump that an input is holding. Returns the jump handle
    (keep it alive)."""
    from rclpy.clock import JumpThreshold
    from rclpy.duration import Duration

    def on_jump(_jump) -> None:
        now = node.get_clock().now().nanoseconds
        for i in inputs:
            i.recheck(now)
    return node.get_clock().create_jump_callback(
        JumpThreshold(min_forward=Duration(nanoseconds=min_forward_ns),
                      min_backward=Duration(nanoseconds=-1), on_clock_change=False),
        post_callback=on_jump)
