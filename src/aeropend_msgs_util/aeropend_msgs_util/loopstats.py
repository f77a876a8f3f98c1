"""Realtime loop figures, measured where the loop closes (ROS-free).

The plant notes when it published each sample, and when the torque answering it came back.

- **late**: a period whose torque did not reach the plant before the next sample was
  published (never answered counts as late too);
- **latency**: sensor to actuator, encoder publish to applied torque received, wall time.

Counts are cumulative and latencies go into a histogram of fixed, logarithmic bins (5 %
wide, 10 µs to 10 s), so memory is bounded however long a node runs, and the figures of
any stretch of a run are the difference of two snapshots (``figures(since=...)``): a
benchmark leaves the start-up out. The same class measures the project's graph (the
plant node, on its ``diagnostics``) and the bare-rclpy chain of the benchmark, so their
figures compare.

:class:`LoopHeadroom` reads a stretch of a run from two of the plant's ``diagnostics``
snapshots and says whether the machine held the loop's rate (:meth:`LoopHeadroom.shortfall`):
the plant says so when it does not, and the by-hand tests skip rather than judge a loop
the machine could not run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

#: histogram bin edges [ns]: 10 µs * 1.05^i
_LOW_NS, _RATIO = 10_000, 1.05
BINS = int(math.ceil(math.log(10e9 / _LOW_NS, _RATIO))) + 1


def _bin(latency_ns: int) -> int:
    if latency_ns <= _LOW_NS:
        return 0
    return min(BINS - 1, 1 + int(math.log(latency_ns / _LOW_NS, _RATIO)))


def _edge_us(i: int) -> float:
    """Upper edge of bin ``i`` [µs] (a percentile is reported as its bin's upper edge)."""
    return _LOW_NS * _RATIO**i / 1e3


class LoopStats:
    """Late periods and sensor-to-actuator latency of a realtime loop, in bounded memory.

    Parameters
    ----------
    window : int
        How many recent samples' publish times are kept: an answer to an older one is not
        counted (it is late anyway).
    """

    def __init__(self, window: int = 1 << 16) -> None:
        self.window = int(window)
        self.sent = np.zeros(self.window, dtype=np.int64)  # publish time by k % window
        self.sent_k = np.full(self.window, -1, dtype=np.int64)  # which k that slot holds
        self.hist = np.zeros(BINS, dtype=np.int64)
        self.published = 0
        self.on_time = 0
        self.max_ns = 0
        self._answered_k = -1  # newest k answered (each k counted once)

    def published_sample(self, k: int, wall_ns: int) -> None:
        """Note that sample ``k`` was published at wall time ``wall_ns``."""
        i = k % self.window
        self.sent[i], self.sent_k[i] = wall_ns, k
        self.published += 1

    def answered(self, k: int, current_k: int, wall_ns: int) -> None:
        """Note that the torque for sample ``k`` arrived at ``wall_ns``.

        The plant was then at sample ``current_k``: late if it had already moved on.
        """
        i = k % self.window
        if self.sent_k[i] != k or k <= self._answered_k:
            return  # a sample older than the window, or one already answered
        self._answered_k = k
        latency = int(wall_ns - self.sent[i])
        self.hist[_bin(latency)] += 1
        if latency > self.max_ns:
            self.max_ns = latency
        if current_k == k:
            self.on_time += 1

    def snapshot(self) -> dict:
        """Return the cumulative counts, as ``diagnostics`` carries them (plain numbers)."""
        return {
            'published': self.published,
            'on_time': self.on_time,
            'max_us': self.max_ns / 1e3,
            'hist': ' '.join(map(str, self.hist.tolist())),
        }

    @staticmethod
    def _counts(now: dict, since: dict | None) -> np.ndarray:
        def hist(s):
            return np.array([int(x) for x in str(s['hist']).split()], dtype=np.int64)

        return hist(now) - (hist(since) if since else 0)

    @staticmethod
    def figures(now: dict, since: dict | None = None) -> dict:
        """Return the figures of the stretch between two snapshots.

        ``samples``, ``late_fraction``, ``p50_us``, ``p99_us`` and ``longest_us`` (the
        stretch's slowest answer; bin upper edges: 5 % resolution), and ``max_us`` (over
        the whole run).
        """
        published = int(now['published']) - (int(since['published']) if since else 0)
        on_time = int(now['on_time']) - (int(since['on_time']) if since else 0)
        counts = LoopStats._counts(now, since)
        out = {
            'samples': published,
            'late_fraction': 1.0 - on_time / published if published > 0 else None,
            'max_us': float(now['max_us']),
        }
        total = int(counts.sum())
        if total:
            cumulative = np.cumsum(counts)
            for name, q in (('p50_us', 0.5), ('p99_us', 0.99)):
                out[name] = _edge_us(int(np.searchsorted(cumulative, q * total)))
            out['longest_us'] = _edge_us(int(np.flatnonzero(counts)[-1]))
        return out

    @staticmethod
    def fraction_later(now: dict, since: dict | None, latency_us: float) -> float | None:
        """Return the fraction of the stretch's answers later than ``latency_us``.

        Whole bins above it (5 % resolution); None without answers.
        """
        counts = LoopStats._counts(now, since)
        total = int(counts.sum())
        if not total:
            return None
        lower_us = np.array([_edge_us(i - 1) if i else 0.0 for i in range(BINS)])
        return float(counts[lower_us >= latency_us].sum()) / total


#: Bounds of a loop that holds its rate over a stretch of a run (:meth:`LoopHeadroom.shortfall`).
#: The median answer within this many periods of its sample. The loop is built for an
#: answer one period late (sample and hold; the published H-infinity loop's delay margin
#: is 0.67 s, so a few periods cost it nothing), but a median of N periods means the
#: processes got the CPU about once every N periods: the graph runs at 1/N of its rate in
#: effect. Measured on a 2-core VM: 1.2-1.5 periods at 1 kHz on a quiet machine, under 2
#: at 250 Hz with ``stress-ng --cpu 2``; 20 (per second 4 to 59) at 1 kHz with
#: ``stress-ng --cpu 2``, where the rod never held pi.
MAX_P50_PERIODS = 5.0
#: No answer later than this [s]: unactuated for half a second at the top, about three
#: time constants of the inverted rod's unstable mode (sqrt(J / k_g) = 0.18 s), a
#: deviation grows tenfold (cosh 3 = 10): the run no longer tests the loop. It is also
#: how far behind the plant falls before it skips sim time (a stall of its own).
MAX_ANSWER_S = 0.5
#: At most this fraction of the answers later than ``FAIL_SAFE_S`` (the plant's default
#: ``torque_timeout``, twice the motor's watchdog): the fail-safes switch the rod's power
#: off for those; beyond 5 % (as a by-hand check asks 95 % of the samples answered) the
#: rod was unpowered too often for the machine's sake to judge the loop.
MAX_FAIL_SAFE_FRACTION = 0.05
FAIL_SAFE_S = 0.1


def _number(values: Mapping, key: str, default=0.0) -> float:
    value = values.get(key, default)
    return float(value)


@dataclass(frozen=True)
class LoopHeadroom:
    """How a realtime loop ran over a stretch of a run, from the plant's ``diagnostics``.

    Build it with :meth:`between` from two snapshots of the plant's diagnostics values
    (a mapping of its keys to numbers or to the strings a ``DiagnosticStatus`` carries).
    ``p50_ms``/``p99_ms`` are the sensor-to-actuator latencies of the stretch (5 %
    bins), ``late_fraction`` the periods whose torque came after the next sample,
    ``longest_ms`` the slowest answer, ``fail_safe_fraction`` the answers later than
    ``FAIL_SAFE_S``, ``late_ticks`` the plant's own ticks that found more than one
    sample due, ``skipped_s`` the sim time it skipped after stalls; None where no
    torque came.
    """

    rate_hz: float
    sim_s: float
    samples: int
    late_fraction: float | None
    p50_ms: float | None
    p99_ms: float | None
    longest_ms: float | None
    fail_safe_fraction: float | None
    late_ticks: int
    skipped_s: float

    @classmethod
    def between(cls, since: Mapping | None, now: Mapping) -> LoopHeadroom:
        """Read the stretch from ``since`` (None: from the start of the run) to ``now``."""

        def loop(values):
            return {k[len('loop ') :]: v for k, v in values.items() if k.startswith('loop ')}

        a, b = loop(now), loop(since) if since is not None else None
        f = LoopStats.figures(a, b)
        before = since if since is not None else {}
        p50, p99, longest = f.get('p50_us'), f.get('p99_us'), f.get('longest_us')
        return cls(
            rate_hz=_number(now, 'rate', math.nan),
            sim_s=_number(now, 't') - _number(before, 't'),
            samples=f['samples'],
            late_fraction=f['late_fraction'],
            p50_ms=None if p50 is None else p50 / 1e3,
            p99_ms=None if p99 is None else p99 / 1e3,
            longest_ms=None if longest is None else longest / 1e3,
            fail_safe_fraction=LoopStats.fraction_later(a, b, FAIL_SAFE_S * 1e6),
            late_ticks=int(_number(now, 'late ticks') - _number(before, 'late ticks')),
            skipped_s=_number(now, 'sim time skipped') - _number(before, 'sim time skipped'),
        )

    def shortfall(self, stalls: bool = True, tail: bool = True) -> list[str]:
        """Say why the machine did not hold the loop's rate over this stretch.

        Empty: it did. The reasons: sim time skipped (``stalls``); the median answer over
        ``MAX_P50_PERIODS`` periods late; an answer later than ``MAX_ANSWER_S``, or over
        ``MAX_FAIL_SAFE_FRACTION`` of them later than ``FAIL_SAFE_S`` (``tail``). The median
        alone says the loop ran late for as long as the stretch (what the plant warns of); a
        stall or the tail may be one moment of it (what a check of the run must know). A
        stretch with no torque at all is not judged on latency (a missing motor is not a
        slow machine).
        """
        out = []
        if stalls and self.skipped_s > 0:
            out.append(f'the plant stalled and skipped {self.skipped_s:.3f} s of sim time')
        if self.p50_ms is not None and self.p50_ms * 1e-3 * self.rate_hz > MAX_P50_PERIODS:
            out.append(
                f'the median torque came {self.p50_ms:.1f} ms after its sample '
                f'({self.p50_ms * 1e-3 * self.rate_hz:.1f} periods; bound '
                f'{MAX_P50_PERIODS:g})'
            )
        if tail and self.longest_ms is not None and self.longest_ms > MAX_ANSWER_S * 1e3:
            out.append(
                f'a torque came {self.longest_ms:.0f} ms after its sample (bound '
                f'{MAX_ANSWER_S * 1e3:g} ms)'
            )
        if (
            tail
            and self.fail_safe_fraction is not None
            and self.fail_safe_fraction > MAX_FAIL_SAFE_FRACTION
        ):
            out.append(
                f'{self.fail_safe_fraction:.1%} of the torques came over '
                f'{FAIL_SAFE_S * 1e3:g} ms after their sample (bound '
                f'{MAX_FAIL_SAFE_FRACTION:.0%})'
            )
        return out

    def describe(self) -> str:
        """Return the figures in one line."""

        def ms(x):
            return 'none' if x is None else f'{x:.1f} ms'

        late = 'none' if self.late_fraction is None else f'{self.late_fraction:.0%}'
        over = 'none' if self.fail_safe_fraction is None else f'{self.fail_safe_fraction:.1%}'
        return (
            f'{self.samples} samples at {self.rate_hz:g} Hz over {self.sim_s:.1f} s: '
            f'{late} of periods late, sensor to actuator p50 {ms(self.p50_ms)}, p99 '
            f'{ms(self.p99_ms)}, slowest {ms(self.longest_ms)}, {over} over '
            f'{FAIL_SAFE_S * 1e3:g} ms; {self.late_ticks} late ticks; '
            f'{self.skipped_s:.3f} s skipped'
        )
