"""Step-response metrics from sampled time series (numpy only).

``step_metrics`` measures one step: peak, overshoot, 10-90 % rise time, settling
time into a +/- band around the final reference, steady-state error, and peak
actuator effort. ``profile_metrics`` splits a piecewise-constant (staircase)
reference into its steps and measures each one over its own window.

Conventions (for a step of size ``step = r_final - y_initial``):

* The window is [t_step, t_end]. Where t_step or t_end falls between samples, the
  signals are linearly interpolated there and the interpolated point is added.
* ``y_initial`` defaults to y interpolated at t_step.
* ``peak`` is max(y) over the window for an upward step and min(y) for a downward
  one. ``overshoot_percent = 100 (peak - r_final)/step``, clipped at 0 when the
  response never passes r_final.
* ``rise_time`` = t90 - t10: the first times the response has covered 10 % and
  90 % of the step, linearly interpolated between samples. None if 90 % is never
  reached.
* ``settling_time_abs`` is the (interpolated) time after which |y - r_final| <=
  band |step| holds until t_end. ``settling_time`` is the same measured from
  t_step. Both are None when the last sample is outside the band. With
  ``hold > 0`` they are also None when the response has been in the band for less
  than ``hold`` seconds at t_end. That catches an oscillation that happens to be
  crossing r_final when the record ends.
* ``steady_state_error`` is the mean of (r_final - y) over the last 5 % of the
  window duration. At least the last two samples are used (one if the window has
  only two). This choice, not "the last 0.5 s", scales with the window, so short
  staircase steps and long runs are treated alike. ``sse_window`` gives the
  averaging length used, in seconds.
* ``peak_u`` is max |u| over the window. ``peak_volts`` is max |volts[:, j]| per
  column (a list, one entry per motor).

``sample_gaps`` finds missing samples in a stream that should be evenly spaced.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    'step_metrics',
    'profile_metrics',
    'sample_gaps',
    'SampleGaps',
    'SSE_FRACTION',
    'GAP_FACTOR',
]

#: fraction of the window duration averaged for the steady-state error
SSE_FRACTION = 0.05
#: a spacing longer than this many median periods is a gap (samples missing)
GAP_FACTOR = 1.5


class SampleGaps(NamedTuple):
    """Gaps of a sampled stream; see :func:`sample_gaps`."""

    period: float  # median spacing [s]
    gaps: int  # how many spacings exceed GAP_FACTOR periods
    missing: int  # samples missing in them (a gap of k periods misses k - 1)
    largest: float  # the largest spacing [s]
    largest_at: float  # the time of the sample that ends it [s]


def sample_gaps(t, factor: float = GAP_FACTOR) -> SampleGaps:
    """Gaps in the times of a stream that should be evenly spaced (e.g. encoder stamps).

    Parameters
    ----------
    t : array_like
        Sample times [s], sorted.
    factor : float
        A spacing longer than ``factor`` times the median spacing is a gap.

    Returns
    -------
    SampleGaps
        The median period, the number of gaps and of missing samples (each gap of
        ``k`` periods, rounded, misses ``k - 1``), and the largest spacing with where
        it ends. With fewer than two samples, or a zero median spacing, nothing is
        counted.
    """
    t = np.asarray(t, dtype=float)
    dt = np.diff(t)
    if len(dt) == 0:
        return SampleGaps(math.nan, 0, 0, math.nan, math.nan)
    period = float(np.median(dt))
    k = int(np.argmax(dt))
    largest, largest_at = float(dt[k]), float(t[k + 1])
    if period <= 0:
        return SampleGaps(period, 0, 0, largest, largest_at)
    long = dt[dt > factor * period]
    # a spacing just over factor periods still rounds to 2 periods: one sample missing
    missing = int(np.sum(np.maximum(np.round(long / period), 2) - 1))
    return SampleGaps(period, int(len(long)), missing, largest, largest_at)


def _as_1d(name, a):
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be numeric') from None
    if arr.ndim != 1:
        raise ValueError(f'{name} must be 1-D, got shape {arr.shape}')
    if arr.size == 0:
        raise ValueError(f'{name} is empty')
    if np.isnan(arr).any():
        raise ValueError(f'{name} contains NaN')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} contains inf')
    return arr


def _scalar(name, v):
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a real number, got {v!r}') from None
    if math.isnan(f):
        raise ValueError(f'{name} is NaN')
    if not math.isfinite(f):
        raise ValueError(f'{name} must be finite, got {v!r}')
    return f


def _check_time(t):
    if t.size < 2:
        raise ValueError(f't needs at least 2 samples, got {t.size}')
    if not np.all(np.diff(t) > 0):
        raise ValueError('t must be strictly increasing')


def _validate_common(t, y, u, volts, yname='y'):
    t = _as_1d('t', t)
    y = _as_1d(yname, y)
    if y.size != t.size:
        raise ValueError(f'{yname} and t have different lengths ({y.size} != {t.size})')
    _check_time(t)
    if u is not None:
        u = _as_1d('u', u)
        if u.size != t.size:
            raise ValueError(f'u and t have different lengths ({u.size} != {t.size})')
    if volts is not None:
        try:
            volts = np.asarray(volts, dtype=float)
        except (TypeError, ValueError):
            raise ValueError('volts must be numeric') from None
        if volts.ndim != 2:
            raise ValueError(f'volts must be an (n, k) array, got shape {volts.shape}')
        if volts.shape[0] != t.size:
            raise ValueError(f'volts and t have different lengths ({volts.shape[0]} != {t.size})')
        if volts.shape[1] == 0:
            raise ValueError('volts has no columns')
        if np.isnan(volts).any():
            raise ValueError('volts contains NaN')
        if not np.all(np.isfinite(volts)):
            raise ValueError('volts contains inf')
    return t, y, u, volts


def _window(t, arrays, t_a, t_b):
    """Return the samples of t (and of each array, along axis 0) in [t_a, t_b].

    The arrays are 1-D or 2-D. Linearly interpolated end points are added when t_a or t_b
    falls between samples.
    """
    inside = (t >= t_a) & (t <= t_b)
    tw = t[inside]
    out = [a[inside] if a is not None else None for a in arrays]

    def interp(a, tq):
        if a.ndim == 1:
            return np.array([np.interp(tq, t, a)])
        return np.array([[np.interp(tq, t, a[:, j]) for j in range(a.shape[1])]])

    if tw.size == 0 or tw[0] > t_a:
        tw = np.concatenate([[t_a], tw])
        out = [
            np.concatenate([interp(a, t_a), w]) if a is not None else None
            for a, w in zip(arrays, out, strict=True)
        ]
    if tw[-1] < t_b:
        tw = np.concatenate([tw, [t_b]])
        out = [
            np.concatenate([w, interp(a, t_b)]) if a is not None else None
            for a, w in zip(arrays, out, strict=True)
        ]
    return tw, out


def _first_crossing(tw, p, level):
    """First (interpolated) time at which the normalised progress p reaches level."""
    idx = np.flatnonzero(p >= level)
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(tw[0])
    p0, p1 = p[i - 1], p[i]
    frac = (level - p0) / (p1 - p0) if p1 != p0 else 1.0
    return float(tw[i - 1] + frac * (tw[i] - tw[i - 1]))


def step_metrics(
    t, y, r_final, *, t_step, y_initial=None, band=0.02, u=None, volts=None, t_end=None, hold=0.0
) -> dict:
    """Metrics of one step response from sampled data.

    Parameters
    ----------
    t, y      : 1-D arrays of equal length; t strictly increasing (s)
    r_final   : reference after the step
    t_step    : time of the step (s), t[0] <= t_step < t_end
    y_initial : output before the step; default y interpolated at t_step
    band      : settling band as a fraction of |step| (default 2 %), 0 < band < 1
    u         : optional control signal (1-D, same length as t) -> 'peak_u' = max |u|
    volts     : optional (n, k) motor voltages -> 'peak_volts' = list of max |v| per column
    t_end     : end of the analysis window (default t[-1]), t_step < t_end <= t[-1]
    hold      : minimum time (s) the response must already have spent in the band at
                t_end to count as settled (default 0: the plain definition)

    Returns a dict with keys: t_step, t_end, y_initial, r_final, step, direction (+1/-1),
    peak, peak_time, overshoot_percent, t10, t90, rise_time, settled,
    settling_time_abs, settling_time, band, steady_state_error, sse_window,
    peak_u, peak_volts. Metrics that cannot be determined are None (rise_time when
    90 % is never reached, the settling times when the response has not settled).
    peak_u and peak_volts are None when u or volts are not given.

    Raises ValueError for NaN or inf in any input (naming it), empty or mismatched
    arrays, non-increasing t, band outside (0, 1), a window outside the data or with
    fewer than 2 points, and a zero step (r_final == y_initial).

    Examples
    --------
    A first-order response 1 - exp(-t): rise time ln 9 = 2.197 s, 2 % settling ln 50 =
    3.912 s, no overshoot.

    >>> import numpy as np
    >>> from aeropend_control.metrics import step_metrics
    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> m = step_metrics(t, 1.0 - np.exp(-t), 1.0, t_step=0.0)
    >>> print(f"rise {m['rise_time']:.3f} s, settles in {m['settling_time']:.3f} s, "
    ...       f"overshoot {m['overshoot_percent']:.1f} %")
    rise 2.197 s, settles in 3.912 s, overshoot 0.0 %
    """
    t, y, u, volts = _validate_common(t, y, u, volts)
    r_final = _scalar('r_final', r_final)
    t_step = _scalar('t_step', t_step)
    band = _scalar('band', band)
    hold = _scalar('hold', hold)
    if not 0.0 < band < 1.0:
        raise ValueError(f'band must be in (0, 1), got {band!r}')
    if hold < 0:
        raise ValueError(f'hold must be >= 0, got {hold!r}')
    t_end = float(t[-1]) if t_end is None else _scalar('t_end', t_end)
    if not t[0] <= t_step <= t[-1]:
        raise ValueError(f't_step={t_step} is outside the data [{t[0]}, {t[-1]}]')
    if not t_end <= t[-1]:
        raise ValueError(f't_end={t_end} is after the last sample {t[-1]}')
    if not t_end > t_step:
        raise ValueError(f't_end={t_end} must be after t_step={t_step}')

    tw, (yw, uw, vw) = _window(t, [y, u, volts], t_step, t_end)
    if tw.size < 2:
        raise ValueError('the window [t_step, t_end] contains fewer than 2 points')
    y0 = float(yw[0]) if y_initial is None else _scalar('y_initial', y_initial)
    step = r_final - y0
    if step == 0.0:
        raise ValueError('zero step size: r_final equals y_initial')
    direction = 1 if step > 0 else -1

    # Peak and overshoot
    k = int(np.argmax(yw)) if direction > 0 else int(np.argmin(yw))
    peak = float(yw[k])
    overshoot = max(0.0, 100.0 * (peak - r_final) / step)

    # Rise time from normalised progress p (0 at y_initial, 1 at r_final)
    p = (yw - y0) / step
    t10 = _first_crossing(tw, p, 0.1)
    t90 = _first_crossing(tw, p, 0.9)
    rise = (t90 - t10) if (t10 is not None and t90 is not None) else None

    # Settling
    tol = band * abs(step)
    e = yw - r_final
    outside = np.abs(e) > tol
    if outside[-1]:
        ts_abs = None
    elif not outside.any():
        ts_abs = float(tw[0])
    else:
        i = int(np.flatnonzero(outside)[-1])
        e0, e1 = e[i], e[i + 1]
        edge = math.copysign(tol, e0)
        frac = (edge - e0) / (e1 - e0) if e1 != e0 else 1.0
        ts_abs = float(tw[i] + frac * (tw[i + 1] - tw[i]))
    if ts_abs is not None and hold > 0 and (t_end - ts_abs) < hold:
        ts_abs = None
    settled = ts_abs is not None

    # Steady-state error: mean over the last SSE_FRACTION of the window
    dur = tw[-1] - tw[0]
    t_from = tw[-1] - SSE_FRACTION * dur
    sel = np.flatnonzero(tw >= t_from)
    if sel.size < 2:
        sel = np.arange(max(tw.size - 2, 0), tw.size)
    sse = float(np.mean(r_final - yw[sel]))
    sse_window = float(tw[-1] - tw[sel[0]])

    return {
        't_step': t_step,
        't_end': t_end,
        'y_initial': y0,
        'r_final': r_final,
        'step': step,
        'direction': direction,
        'peak': peak,
        'peak_time': float(tw[k]),
        'overshoot_percent': overshoot,
        't10': t10,
        't90': t90,
        'rise_time': rise,
        'settled': settled,
        'settling_time_abs': ts_abs,
        'settling_time': (ts_abs - t_step) if settled else None,
        'band': band,
        'steady_state_error': sse,
        'sse_window': sse_window,
        'peak_u': float(np.max(np.abs(uw))) if uw is not None else None,
        'peak_volts': [float(v) for v in np.max(np.abs(vw), axis=0)] if vw is not None else None,
    }


def profile_metrics(
    t, y, r, *, band=0.02, u=None, volts=None, atol=None, include_initial=False, hold=0.0
) -> list[dict]:
    """Split a piecewise-constant reference r into its steps and measure each one.

    A step starts at the first sample t[i] where |r[i] - r[i-1]| > atol. Its window
    runs to the last sample before the next change, or to t[-1] for the last step.
    Each step is measured with step_metrics(t, y, r[i], t_step=t[i], t_end=...),
    with y_initial = r[i - 1] (the commanded step; y[0] for the initial one), and the same
    band, u, volts and hold. Every returned
    dict also has 'index' (step number), 'i_start' and 'r_initial' (reference
    before the change).

    atol defaults to 1e-9 * max(1, max|r|). If include_initial is True, the
    segment before the first change is also treated as a step from y[0] to r[0]
    at t[0], for a reference that is already non-zero at the start. A step window
    with fewer than 2 samples raises ValueError, because r is then not a staircase.
    A step whose r_final equals y at its start (zero step) also raises ValueError,
    via step_metrics.
    """
    t, y, u, volts = _validate_common(t, y, u, volts)
    r = _as_1d('r', r)
    if r.size != t.size:
        raise ValueError(f'r and t have different lengths ({r.size} != {t.size})')
    if atol is None:
        atol = 1e-9 * max(1.0, float(np.max(np.abs(r))))
    else:
        atol = _scalar('atol', atol)
        if atol < 0:
            raise ValueError(f'atol must be >= 0, got {atol!r}')
    changes = (np.flatnonzero(np.abs(np.diff(r)) > atol) + 1).tolist()
    starts = ([0] if include_initial else []) + changes
    bounds = changes + [t.size]
    if include_initial:
        ends = bounds
    else:
        ends = bounds[1:]
    out = []
    # starts and ends have one entry per step either way (len(changes) + include_initial)
    for n, (i, j) in enumerate(zip(starts, ends, strict=True)):
        if j - i < 2:
            raise ValueError(
                f'r is not piecewise constant enough: the step at t={t[i]} '
                f'lasts fewer than 2 samples'
            )
        # each step measured against the commanded one (from the previous reference), not
        # from wherever θ happened to be: a rod drifting towards the next reference read
        # as a 33 181 % overshoot of the few mrad left to go
        base = float(r[i - 1]) if i > 0 else float(y[i])
        m = step_metrics(
            t,
            y,
            float(r[i]),
            t_step=float(t[i]),
            t_end=float(t[j - 1]),
            y_initial=base,
            band=band,
            u=u,
            volts=volts,
            hold=hold,
        )
        m['index'] = n
        m['i_start'] = i
        m['r_initial'] = float(r[i - 1]) if i > 0 else None
        out.append(m)
    return out
