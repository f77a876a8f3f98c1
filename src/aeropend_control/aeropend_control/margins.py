"""Robustness figures of a SISO unity-feedback loop L = G K (ROS-free).

The frequency-domain rows of issue 21's table, each from python-control and slycot, each
checked for what it is.

* Gain margins, upward and downward (:func:`gain_margins`). A loop with two integrators
  (the feedback-linearized plant's and an integral K's) is conditionally stable: it goes
  unstable if its gain rises *or* drops far enough. ``control.stability_margins(L,
  returnall=True)`` lists every phase crossover; the loop's stability can change only at a
  gain 1/|L| of one of them, so the nearest such gains above and below 1 where the closed loop
  (its eigenvalues, not a plot) really turns unstable bound the stable range. None: no gain
  that way destabilizes.
* Disk margin, skew 0 (:func:`disk_margin`): α = 1/‖S − 1/2‖∞ (Seiler, Packard and Gahinet
  2020, the balanced disk), the loop stays stable for any simultaneous gain and phase change
  in the disk, so for gains in [(2 − α)/(2 + α), (2 + α)/(2 − α)] and phases within
  ±2 arctan(α/2). The norm is slycot's ab13dd (``control.norm``), not a frequency grid: a
  grid gives a lower bound of a peak, ab13dd the peak to its tolerance; ``control.
  disk_margins`` on a grid agrees (``tests/test_margins.py``).
* Delay margin (:func:`delay_margin`): the smallest PM_i / ω_i over the gain crossovers.
* Sensitivity peaks (:func:`peak`): ‖S‖∞, ‖T‖∞, ‖K S‖∞ by ``control.norm`` (ab13dd).
* The largest gravity error kept stable (:func:`largest_stable_gravity_error`): at θ = π a
  plant whose k_g is (1 + δ) times the one the feedback linearization cancels adds a
  negative stiffness δ k_g: G_δ = 1/(J s² + b s − δ k_g). The largest δ with every
  error in [0, δ] stable, by a scan then bisection on the closed loop's eigenvalues.
"""

from __future__ import annotations

import math

import control
import numpy as np

__all__ = [
    'closed_loop_stable',
    'gain_margins',
    'disk_margin',
    'delay_margin',
    'peak',
    'largest_stable_gravity_error',
]

#: a gain this much past a candidate 1/|L(jω_pc)| decides whether stability changed there
_GAIN_PROBE = 1e-6


def _loop_matrix(g: control.StateSpace, k: control.StateSpace, gain: float) -> np.ndarray:
    """Return the A matrix of the loop u = gain K (r − y), y = G u (G strictly proper)."""
    ag, bg, cg = g.A, g.B, g.C
    ak, bk, ck, dk = k.A, gain * k.B, k.C, gain * k.D
    return np.block([[ag - bg @ dk @ cg, bg @ ck], [-bk @ cg, ak]])


def closed_loop_stable(g: control.StateSpace, k: control.StateSpace, gain: float = 1.0) -> bool:
    """Every eigenvalue of the loop closed by ``gain`` K in the open left half-plane."""
    return bool(np.max(np.linalg.eigvals(_loop_matrix(g, k, gain)).real) < 0.0)


def gain_margins(
    g: control.StateSpace, k: control.StateSpace
) -> tuple[float | None, float | None]:
    """Return the (upward, downward) gain margins in dB of the stable loop G K.

    They are the gain changes, above and below 1, at which the closed loop turns unstable
    (downward negative), or None where no change that way does.
    """
    gm = np.atleast_1d(control.stability_margins(g * k, returnall=True)[0])
    candidates = np.unique(gm[np.isfinite(gm) & (gm > 0.0)])
    up = next(
        (c for c in candidates if c > 1.0 and not closed_loop_stable(g, k, c * (1 + _GAIN_PROBE))),
        None,
    )
    down = next(
        (
            c
            for c in candidates[::-1]
            if c < 1.0 and not closed_loop_stable(g, k, c * (1 - _GAIN_PROBE))
        ),
        None,
    )
    return (
        None if up is None else 20.0 * math.log10(up),
        None if down is None else 20.0 * math.log10(down),
    )


def peak(sys: control.StateSpace) -> float:
    """‖sys‖∞ by ``control.norm`` (slycot ab13dd, relative tolerance 1e-10)."""
    return float(control.norm(sys, 'inf', tol=1e-10))


def disk_margin(s: control.StateSpace) -> tuple[float, float, float]:
    """Return (α, gain margin ± dB, phase margin ± degrees) of the balanced (skew 0) disk.

    From the sensitivity ``s``: α = 1/‖S − 1/2‖∞.
    """
    alpha = 1.0 / peak(s - 0.5)
    if alpha >= 2.0:  # the disk covers every gain: no finite gain margin
        return alpha, math.inf, math.degrees(2.0 * math.atan(alpha / 2.0))
    return (
        alpha,
        20.0 * math.log10((2.0 + alpha) / (2.0 - alpha)),
        math.degrees(2.0 * math.atan(alpha / 2.0)),
    )


def delay_margin(loop: control.StateSpace) -> float:
    """Return the smallest pure delay [s] that destabilizes the stable ``loop``.

    It is min PM_i / ω_i over its gain crossovers (PM in (0, 2π)); inf without a crossover.
    """
    _gm, pm, _sm, _wpc, wgc, _wms = control.stability_margins(loop, returnall=True)
    pairs = [
        (math.radians(p % 360.0), w)
        for p, w in zip(np.atleast_1d(pm), np.atleast_1d(wgc), strict=True)
        if np.isfinite(p) and w > 0
    ]
    return min((p / w for p, w in pairs), default=math.inf)


def largest_stable_gravity_error(
    k: control.StateSpace,
    J: float,
    b: float,
    k_g: float,
    *,
    motor_lag: float = 0.0,
    limit: float = 1.0,
    step: float = 0.0025,
    tol: float = 1e-6,
) -> float:
    """Return the largest stable gravity error δ ≤ ``limit``.

    The loop of K with G_δ = 1/(J s² + b s − δ k_g) is stable for every error in [0, δ]
    (plant gravity above the model's by δ, linearized at θ = π), the thrust through
    1/(motor_lag s + 1) if motor_lag > 0: a scan by ``step``, then bisection to ``tol``.
    0 if the nominal loop is unstable.
    """
    lag = control.tf([1.0], [motor_lag, 1.0]) if motor_lag > 0.0 else 1.0

    def stable(delta: float) -> bool:
        g = control.ss(control.tf([1.0], [J, b, -delta * k_g]) * lag)
        return closed_loop_stable(g, k)

    if not stable(0.0):
        return 0.0
    lo = 0.0
    while lo < limit:
        hi = min(lo + step, limit)
        if not stable(hi):
            break
        lo = hi
    else:
        return limit
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo
