"""What a closed-loop run of the switched controller shows.

Read as the paper reads its figures: tracking per reference segment, the time spent on
each gain σ, chattering.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from ..simulation.closed_loop import SimulationResult


def segment_metrics(
    result: SimulationResult,
    boundaries: Sequence[float],
    theta_init: float | None = None,
    sse_window: float = 1.0,
) -> list[dict]:
    """Measure each segment [b_k, b_{k+1}) of a piecewise-constant reference.

    Each segment is the step from the previous segment's reference (or ``theta_init``,
    else θ(0), for the first) to this one.

    Parameters
    ----------
    result : SimulationResult
        The run.
    boundaries : sequence of float
        The segments' boundaries, s (n + 1 of them for n segments).
    theta_init : float, optional
        Where the first step starts from; θ(0) if None.
    sse_window : float
        The length (s) of each segment's tail that ``sse_max`` covers.

    Returns
    -------
    list of dict
        Per segment: ``t0``, ``t1``, ``r_from``, ``r_to``; ``overshoot_pct`` =
        100·max(0, max((θ − r)·sign(step)))/|step|; ``sse`` = |θ − r| at the segment's last
        sample; ``sse_max`` = max |θ − r| over its last ``sse_window`` s.

    Raises
    ------
    ValueError
        If a segment has fewer than two samples.
    """
    t, th, r = result.t, result.theta, result.r
    out = []
    prev = th[0] if theta_init is None else theta_init
    for a, b in itertools.pairwise(boundaries):
        idx = np.nonzero((t >= a) & (t < b))[0]
        if len(idx) < 2:
            raise ValueError(f'segment [{a}, {b}) has fewer than two samples')
        seg_r = r[idx[len(idx) // 2]]
        step = seg_r - prev
        err = th[idx] - seg_r
        over = (
            100.0 * max(0.0, float(np.max(err * np.sign(step)))) / abs(step) if step != 0 else 0.0
        )
        tail = idx[t[idx] >= t[idx[-1]] - sse_window]
        out.append(
            {
                't0': a,
                't1': b,
                'r_from': float(prev),
                'r_to': float(seg_r),
                'overshoot_pct': over,
                'sse': float(abs(err[-1])),
                'sse_max': float(np.max(np.abs(th[tail] - seg_r))),
            }
        )
        prev = seg_r
    return out


def sigma_fractions(sigma: np.ndarray, N: int = 8) -> np.ndarray:
    """Fraction of samples spent on each σ = 1 … N."""
    sigma = np.asarray(sigma, dtype=int)
    return np.bincount(sigma - 1, minlength=N)[:N] / max(1, len(sigma))


def chattering(result: SimulationResult, t_from: float, t_to: float) -> dict:
    """Measure the switching activity on [t_from, t_to).

    Returns
    -------
    dict
        ``switches_per_s`` (σ changes per second), ``ripple_pp`` and ``ripple_cmd_pp``
        (applied and commanded torque, peak to peak, N m) and ``sigmas`` (the σ used).
    """
    m = (result.t >= t_from) & (result.t < t_to)
    if m.sum() < 2:
        raise ValueError(f'window [{t_from}, {t_to}) has fewer than two samples')
    s = result.sigma[m]
    dur = m.sum() * (result.t[1] - result.t[0])
    return {
        'switches_per_s': float(np.count_nonzero(np.diff(s))) / dur,
        'ripple_pp': float(np.ptp(result.u[m])),
        'ripple_cmd_pp': float(np.ptp(result.u_cmd[m])),
        'sigmas': sorted(set(int(v) for v in s)),
    }
