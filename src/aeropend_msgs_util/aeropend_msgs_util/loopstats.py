"""Realtime loop figures, measured where the loop closes (ROS-free): the plant notes when
it published each sample, and when the torque answering it came back.

- **late**: a period whose torque did not reach the plant before the next sample was
  published (never answered counts as late too);
- **latency**: sensor to actuator, encoder publish to applied torque received, wall time.

Counts are cumulative and latencies go into a histogram of fixed, logarithmic bins (5 %
wide, 10 µs to 10 s), so memory is bounded however long a node runs, and the figures of
any stretch of a run are the difference of two snapshots (``figures(since=...)``): a
benchmark leaves the start-up out. The same class measures the project's graph (the
plant node, on its ``diagnostics``) and the bare-rclpy chain of the benchmark, so their
figures compare.
"""

from __future__ import annotations

import math
from typing import Optional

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
    return _LOW_NS * _RATIO ** i / 1e3


class LoopStats:

    def __init__(self, window: int = 1 << 16) -> None:
        self.window = int(window)
        self.sent = np.zeros(self.window, dtype=np.int64)      # publish time by k % window
        self.sent_k = np.full(self.window, -1, dtype=np.int64)  # which k that slot holds
        self.hist = np.zeros(BINS, dtype=np.int64)
        self.published = 0
        self.on_time = 0
        self.max_ns = 0
        self._answered_k = -1   # newest k answered (each k counted once)

    def published_sample(self, k: int, wall_ns: int) -> None:
        i = k % self.window
        self.sent[i], self.sent_k[i] = wall_ns, k
        self.published += 1

    def answered(self, k: int, current_k: int, wall_ns: int) -> None:
        """The torque for sample ``k`` arrived at ``wall_ns`` while the plant was at
        ``current_k`` (late if it had already moved on)."""
        i = k % self.window
        if self.sent_k[i] != k or k <= self._answered_k:
            return   # a sample older than the window, or one already answered
        self._answered_k = k
        latency = int(wall_ns - self.sent[i])
        self.hist[_bin(latency)] += 1
        if latency > self.max_ns:
            self.max_ns = latency
        if current_k == k:
            self.on_time += 1

    def snapshot(self) -> dict:
        """The cumulative counts, as ``diagnostics`` carries them (all plain numbers)."""
        return {'published': self.published, 'on_time': self.on_time,
                'max_us': self.max_ns / 1e3, 'hist': ' '.join(map(str, self.hist.tolist()))}

    @staticmethod
    def figures(now: dict, since: Optional[dict] = None) -> dict:
        """samples, late_fraction, p50_us, p99_us (bin upper edges: 5 % resolution), and
        max_us (over the whole run) between two snapshots."""
        def hist(s):
            return np.array([int(x) for x in str(s['hist']).split()], dtype=np.int64)
        published = int(now['published']) - (int(since['published']) if since else 0)
        on_time = int(now['on_time']) - (int(since['on_time']) if since else 0)
        counts = hist(now) - (hist(since) if since else 0)
        out = {'samples': published,
               'late_fraction': 1.0 - on_time / published if published > 0 else None,
               'max_us': float(now['max_us'])}
        total = int(counts.sum())
        if total:
            cumulative = np.cumsum(counts)
            for name, q in (('p50_us', 0.5), ('p99_us', 0.99)):
                out[name] = _edge_us(int(np.searchsorted(cumulative, q * total)))
        return out
