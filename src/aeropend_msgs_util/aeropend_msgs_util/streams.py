"""What an input stream admits (ROS-free).

One writer, stamps in order, a new timeline only when it is confirmed.

Every input of an aeropend node (encoder, reference, torque command, applied torque,
/clock) is a stream of stamped samples with one writer, delivered in order. Two things can
break that, and neither may change a node's state on its own:

- **A second writer** (a stray ``ros2 topic pub``, a second controller started by
  mistake). DDS numbers each writer's samples (the publication sequence number of the
  message info), so a sample whose number does not continue the followed writer's count
  comes from another writer and is refused (:class:`WriterTracker`), unless the followed
  writer has gone silent (``handover_s`` and ten of its own usual gaps) and ``confirm``
  consecutively numbered samples of the newcomer confirm it: a restarted node takes over.
  A gap in the followed writer's numbers is a loss, not another writer, when the graph
  shows no other writer or the others have been as silent (a SIGKILLed writer stays in
  the graph for its lease) and the writer's own rate explains the gap.
- **A stamp out of line**: one sample stamped 0, or far ahead (more than ``steps`` of the
  stream's own sample periods). A stamp behind the stream's newest is a new timeline (a
  restarted plant, a looping replay), and one far ahead a gap (a realtime plant that
  skipped time), only if the clock says so too or ``confirm`` consecutive samples
  continue it; until then it is held, and an in-line sample refuses what was held
  (:class:`StampTimeline`). A jump back by less than one period is two samples out of
  order, and the stream wins over a lone one: if the sample back is one period after the
  one before the newest (and the newest is not), the newest was the lone early one and
  is retracted; otherwise only ``confirm`` samples confirm the sample back.

The cases that set these rules (issue 25): docs/notes/node-runtime.md.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

#: verdicts of :meth:`StampTimeline.admit`
ACCEPT = 'accept'  # the next sample of the current timeline
DUPLICATE = 'duplicate'  # the same stamp again
HELD = 'held'  # out of line: held until it is confirmed or refused
GAP = 'gap'  # a jump ahead, confirmed: the same timeline goes on
NEW_TIMELINE = 'new'  # a jump back, confirmed: start over, then take ``released``
RETRACT = 'retract'  # the newest was a lone early sample: retract it, take ``released``


@dataclass
class Admission:
    """The verdict on a sample, and the held samples it releases or refuses."""

    verdict: str
    released: list = field(default_factory=list)  # (stamp, payload) to take now, in order
    refused: int = 0  # held samples of a false jump, refused by this sample
    retracted: int | None = None  # RETRACT: the stamp of the lone early sample


_ACCEPTED = Admission(ACCEPT)  # the common case, shared (never modified)
_DUPLICATE = Admission(DUPLICATE)


class StampTimeline:
    """The stamp policy of one stream (see the module docstring).

    A stamp is in line when it is ahead of the newest by at most ``tolerance``: ``steps``
    times the stream's own sample period (the smallest step seen on this timeline: lost
    samples only make larger ones), at least ``min_tolerance_ns``. Anything else is held
    until the clock corroborates it (is as near), or ``confirm``
    consecutive samples continue it, or an in-line sample refuses it. Confirmed, a jump
    ahead is a gap in the same timeline (a skip of a realtime plant); a jump back is a
    new timeline (a restarted plant, a looping replay): the node starts over.

    Parameters
    ----------
    min_tolerance_ns : int
        Smallest tolerance (also the only one before a period is known: then any step
        ahead up to ``first_step_ns`` is in line).
    steps : int
        Tolerance in sample periods.
    confirm : int
        Consecutive, mutually consistent out-of-line samples that confirm a jump when no
        clock corroborates it.
    """

    def __init__(
        self,
        min_tolerance_ns: int = 10_000_000,
        steps: int = 20,
        confirm: int = 3,
        first_step_ns: int = 10_000_000_000,
    ) -> None:
        if min_tolerance_ns <= 0 or confirm < 1 or steps < 1:
            raise ValueError(
                f'need min_tolerance_ns > 0, steps >= 1 and confirm >= 1, got '
                f'{min_tolerance_ns}, {steps}, {confirm}'
            )
        self.min_tolerance_ns, self.steps = int(min_tolerance_ns), int(steps)
        self.confirm, self.first_step_ns = int(confirm), int(first_step_ns)
        self.last: int | None = None
        self.before: int | None = None  # the stamp taken before ``last`` on its timeline
        self.period_before: int | None = None  # the period before ``last`` came
        self.period: int | None = None
        self.tolerance = self.first_step_ns
        self.held: list[tuple[int, Any]] = []

    def reset(self) -> None:
        """Forget the timeline: the next sample starts one."""
        self.last = self.before = self.period_before = None
        self._set_period(None)
        self.held.clear()

    def _set_period(self, period: int | None) -> None:
        self.period = period
        self.tolerance = (
            self.first_step_ns
            if period is None
            else max(self.min_tolerance_ns, self.steps * period)
        )

    def _corroborated(self, stamp: int, clock_ns) -> bool:
        """Tell whether a clock is at the held stamp.

        Within the tolerance, or the minimum one when the stream's period is not known.
        ``clock_ns``: a time, a list of times (any one
        near is enough), a callable giving either, or None. None stands for a clock that
        has no time yet (a peer stream that has had no sample): it corroborates nothing,
        in a list as alone, so a sample that comes before the one it is judged against
        is held, never a crash.
        """
        if callable(clock_ns):
            clock_ns = clock_ns()
        if clock_ns is None:
            return False
        near = self.min_tolerance_ns if self.period is None else self.tolerance
        times = clock_ns if isinstance(clock_ns, (list, tuple)) else (clock_ns,)
        return any(t is not None and abs(stamp - t) <= near for t in times)

    def admit(self, stamp: int, payload: Any = None, clock_ns=None) -> Admission:
        """Judge a sample.

        Parameters
        ----------
        stamp : int
            The sample's stamp, ns.
        payload : object
            What the sample carries; given back in :attr:`Admission.released`.
        clock_ns : int, list of int, callable or None
            The time to corroborate a jump with (a value, or a callable asked only for a
            sample out of line), or None.

        Returns
        -------
        Admission
        """
        last = self.last
        if last is None:
            self.last = stamp
            return _ACCEPTED
        step = stamp - last
        if 0 < step <= self.tolerance:
            self.before, self.last, self.period_before = last, stamp, self.period
            if self.period is None or step < self.period:
                self._set_period(step)
            if not self.held:
                return _ACCEPTED
            refused, self.held = len(self.held), []
            return Admission(ACCEPT, refused=refused)
        if step == 0:
            return _DUPLICATE
        if self._lone_early(stamp):
            refused, self.held = len(self.held), []
            self.last = stamp  # (``before`` stays: the stream's step from it was this one)
            self._set_period(self.period_before)
            return Admission(RETRACT, [(stamp, payload)], refused=refused, retracted=last)
        refused = 0
        # (held samples continue each other by any step ahead up to first_step_ns: the
        # stream's rate may have changed with its timeline, a plant restarted at another)
        if self.held and not 0 < stamp - self.held[-1][0] <= self.first_step_ns:
            refused, self.held = len(self.held), []  # not one jump with this one
        self.held.append((stamp, payload))
        if len(self.held) >= self.confirm or (
            not self._within_a_period_back(stamp) and self._corroborated(stamp, clock_ns)
        ):
            return self._release(refused)
        return Admission(HELD, refused=refused)

    def recheck(self, clock_ns: int) -> Admission | None:
        """On a jump of the clock: the held jump, if the clock now corroborates it."""
        if (
            self.held
            and not self._within_a_period_back(self.held[0][0])
            and self._corroborated(self.held[-1][0], clock_ns)
        ):
            return self._release(0)
        return None

    def _within_a_period_back(self, stamp: int) -> bool:
        """Tell whether ``stamp`` is behind the newest by less than one period.

        Two samples out of order, no restart a clock can confirm (a restarted plant goes
        back further); only samples can.
        """
        last, period = self.last, self.period
        return last is not None and period is not None and 0 < last - stamp < period

    def _lone_early(self, stamp: int) -> bool:
        """Tell whether ``stamp``, behind the newest, is the stream's next sample.

        It is, and the newest is not, when it lies one period after the sample before the
        newest and the newest does not (the stream's grid decides, where its stamps keep
        one).
        """
        before, period, last = self.before, self.period_before, self.last
        return (
            before is not None
            and period is not None
            and last is not None
            and before < stamp < last
            and stamp - before == period
            and last - before != period
        )

    def _release(self, refused: int) -> Admission:
        released, self.held = self.held, []
        last = self.last
        assert last is not None  # (a held sample came after a first, accepted one)
        back = released[0][0] < last
        steps = [b[0] - a[0] for a, b in itertools.pairwise(released)]
        if not back:
            # A jump ahead: taken as the period until the next step says otherwise (if the
            # stream's rate dropped, its steps are in line again; if it was a gap, the next
            # step shrinks the period back)
            steps.append(released[0][0] - last)
        self.before = released[-2][0] if len(released) > 1 else None
        self.period_before = None
        self.last = released[-1][0]
        if steps:  # (else the old period: a restarted plant keeps its rate)
            self._set_period(min(steps))
        return Admission(NEW_TIMELINE if back else GAP, released=released, refused=refused)


class WriterTracker:
    """Which writer a stream follows, from the publication sequence numbers of its samples.

    Parameters
    ----------
    window : int
        A sample numbered at most this far past the followed writer's last is its (the
        numbers in between were lost: counted in ``lost``) when the graph shows no other
        writer, or when every other writer has been silent (no sample of theirs refused)
        for the hand-over time and the followed writer's own rate of publication
        explains the gap (a SIGKILLed writer stays in the graph for its lease, 20 s in
        Fast DDS, but publishes nothing: it must not turn the next writer's losses into
        refusals).
    handover_s : float
        After this much silence (wall seconds) of the followed writer, and ``GAPS`` of its
        usual gaps between samples, another writer may be its successor (a restarted
        node) ...
    confirm : int
        ... once this many consecutively numbered samples of it have come (while the
        followed writer is still in the graph; gone, the next writer is taken at once).
    """

    #: silence of the followed writer, in its own usual gaps, before a hand-over
    GAPS = 10
    #: a gap in the numbering, with other (silent) writers in the graph, is a loss if the
    #: followed writer could have published it since its last sample (by the samples'
    #: publication times): at most this many times its usual rate
    RATE_SLACK = 2.0

    def __init__(self, window: int = 1000, handover_s: float = 0.1, confirm: int = 3) -> None:
        # (with several writers in the graph, only the very next number is the followed
        # writer's unless the others are silent: another one may number near it)
        self.window, self.handover_s = int(window), float(handover_s)
        self.seq: int | None = None
        self.last_s = 0.0
        self.lost = 0
        self.changes = 0  # times the stream took a new writer
        self.confirm = int(confirm)
        self.gap_s = 0.0  # the followed writer's usual gap (a moving average) [wall s]
        self.sent_s: float | None = None  # when its last sample was published [wall s]
        self.period_s = 0.0  # its usual time between two numbers, by publication [s]
        self.others_s = -math.inf  # when another writer's sample last came [wall s]
        # (its last number, samples seen, ``others_s`` before its run began)
        self._candidate: tuple[int, int, float] | None = None

    def admit(
        self,
        seq: int | None,
        now_s: float,
        writer_count: Callable[[], int] = lambda: 1,
        sent_s: float | None = None,
    ) -> bool:
        """Tell whether a sample numbered ``seq`` comes from the followed writer.

        ``seq`` None: the middleware does not number them. ``writer_count()`` is only asked
        when it may not. ``sent_s``: when the sample was published (its source
        timestamp), or None.
        """
        if seq is None:
            return True
        if self.seq is not None:
            ahead = seq - self.seq
            if ahead == 1 or (
                0 < ahead <= self.window and self._lost(ahead, now_s, sent_s, writer_count)
            ):
                self.lost += ahead - 1
                self.gap_s += 0.1 * (now_s - self.last_s - self.gap_s)
                if sent_s is not None and self.sent_s is not None:
                    period = (sent_s - self.sent_s) / ahead
                    self.period_s += (0.1 if self.period_s else 1.0) * (period - self.period_s)
                self._candidate = None
            elif writer_count() > 1 and not self._succeeds(seq, now_s):
                self.others_s = now_s
                return False
            else:
                # the writer followed until now is one of the others from here on
                before = self._candidate[2] if self._candidate is not None else self.others_s
                self.others_s = max(before, self.last_s)
                self.changes += 1
                self.gap_s, self.period_s, self._candidate = 0.0, 0.0, None
        self.seq, self.last_s, self.sent_s = seq, now_s, sent_s
        return True

    def _silence_s(self) -> float:
        """Return how long a writer must be silent to count as gone [wall s]."""
        return max(self.handover_s, self.GAPS * self.gap_s)

    def _lost(
        self, ahead: int, now_s: float, sent_s: float | None, writer_count: Callable[[], int]
    ) -> bool:
        """Tell whether numbers up to ``ahead`` past the followed writer's last were lost.

        They were when no other writer is in the graph, or when the others have been
        silent for the hand-over time (a dead one still in the graph: issue 25, a
        SIGKILLed plant's) and the followed writer could have published them between its
        last sample and this one, by their publication times (a stranger numbered near
        it, published right after one of its samples, is refused). By publication, not
        arrival: a reader held up gets the samples before the loss late and the one
        after it at once.
        """
        if writer_count() <= 1:
            return True
        if sent_s is None or self.sent_s is None or self.period_s <= 0.0:
            return False
        if now_s - self.others_s <= self._silence_s():
            return False
        return ahead <= self.RATE_SLACK * (sent_s - self.sent_s) / self.period_s

    def _succeeds(self, seq: int, now_s: float) -> bool:
        """Tell whether another writer's sample makes that writer the followed one.

        It does when the followed writer has been silent long enough and this is the
        ``confirm``-th consecutively numbered sample of the newcomer.
        """
        silent = now_s - self.last_s > self._silence_s()
        last = self._candidate
        if last is not None and seq == last[0] + 1:
            run, before = last[1] + 1, last[2]
        else:
            run, before = 1, self.others_s
        self._candidate = (seq, run, before) if silent else None
        return silent and run >= self.confirm


class Tally:
    """Counts per reason (samples refused, dropped, lost), for logs and diagnostics."""

    def __init__(self) -> None:
        self.counts: Counter = Counter()

    def add(self, reason: str, n: int = 1) -> None:
        """Count ``n`` more for ``reason``."""
        if n:
            self.counts[reason] += n

    def __getitem__(self, reason: str) -> int:
        return self.counts[reason]

    def total(self) -> int:
        """Return the count over every reason."""
        return sum(self.counts.values())

    def as_dict(self) -> dict[str, int]:
        """Return the counts by reason, sorted by reason."""
        return dict(sorted(self.counts.items()))
