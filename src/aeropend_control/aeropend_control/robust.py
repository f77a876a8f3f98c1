"""The robust design of issue 21 and the reference-model prefilter (ROS-free).

It uses numpy, scipy and python-control only.

Why fixed structure, not another weight in the four-block problem. The integral design's
loop (:func:`aeropend_control.hinf.integral_design`) is fragile because the full-order
central controller spends its freedom on the W1/W2 shape of eq. 3.16, and the issue's
table asks for eleven figures at once (margins both ways, a disk, three peaks, a delay,
a gravity error, and three time-domain rows). Weights that bound each of them reach the
targets only by trial, and each trial is a new γ edge to keep clear of. A PIDF,

    K(s) = kp + ki / s + kd s / (τ s + 1),

tuned by ``scipy.optimize`` on the H∞ norms and margins themselves, states every target as
what it is: python-control has ``norm``, ``disk_margins`` and ``stability_margins`` but no
``hinfstruct``, so :func:`tune_pidf` is that, for four parameters. It minimizes the time the
response to a 0.005 N m torque bias at θ = π takes to come within 1 mrad for good, subject to
hard bounds (penalties) on ‖S‖∞, ‖T‖∞, ‖K S‖∞, the disk margin α = 1/‖S − 1/2‖∞, the phase,
gain and delay margins, and the bias response's peak and 0.01 rad time, each a little inside
the issue's target (:data:`TUNING_BOUNDS`). The pure integrator makes the steady error under
any constant torque exactly zero.

The tuned gains are stored (:data:`ROBUST_GAINS`), as the paper prints eq. 3.18: the design
is then the same numbers on every CPU and costs nothing at a node's start; :func:`tune_pidf`
from them returns them (``tests/test_robust.py``), and every figure is recomputed from
them by ``hinf.loop_figures``. Nothing in it sits on an edge: no Riccati equation, no γ,
and every bound holds with slack, so an OpenBLAS kernel's last bits cannot change its
stability (checked under OPENBLAS_CORETYPE=Sandybridge and Prescott).

Reference model (:func:`reference_model_prefilter`). u = K (F r − θ) with F = T_d / T,
T = G K / (1 + G K) on the nominal Gn and T_d = ω⁴ / (s + ω)⁴: on the model r → θ is T_d
itself, whatever K is, and the feedback keeps every robustness figure (F acts on r alone).
ω = 6 rad/s (:data:`REFERENCE_MODEL_BANDWIDTH`): the π step settles (2 %) in 1.51 s without
overshoot, and the torque it needs, k_g sin θ + J θ'' + b θ', peaks at 0.859 N m, below
the 0.9 the issue asks (ω = 5: 1.82 s; ω = 7: 1.30 s, 0.864 N m but more on the real rig's
voltage). F's poles are T's zeros, i.e. K's zeros: F is stable when K is minimum phase, and
proper when K's relative degree is at most 2 (both checked).
"""

from __future__ import annotations

import math

import control
import numpy as np
from scipy import optimize

from .hinf import HinfDesign, nominal_plant

__all__ = [
    'ROBUST_GAINS',
    'REFERENCE_MODEL_BANDWIDTH',
    'TUNING_BOUNDS',
    'pidf',
    'robust_design',
    'reference_model',
    'reference_model_prefilter',
    'tuning_cost',
    'tune_pidf',
]

#: (kp [N m/rad], ki [N m/(rad s)], kd [N m s/rad], τ [s]) from :func:`tune_pidf`, to the
#: digits that keep every figure to the printed one
ROBUST_GAINS = (0.2344468, 0.23409795, 0.10575097, 0.06186325)
#: T_d = ω⁴ / (s + ω)⁴ [rad/s]
REFERENCE_MODEL_BANDWIDTH = 6.0
#: the tuner's hard bounds, each inside issue 21's target (in brackets)
TUNING_BOUNDS = dict(
    S_inf=1.36,  # (1.4)
    T_inf=1.55,  # (1.6)
    KS_inf=1.95,  # (2) N m/rad
    disk_margin=0.88,  # (0.828: ±7.5 dB / 45°) α = 1/||S - 1/2||inf
    phase_margin_deg=47.0,  # (45)
    delay_margin_s=0.21,  # (0.2)
    gain_margin_down_db=-12.5,  # (-12)
    bias_peak_rad=0.019,  # (0.020) for 0.005 N m
    bias_within_10mrad_s=1.6,  # (1.7)
)
#: the torque bias of the issue's row [N m]
BIAS = 0.005

_W = np.logspace(-3, 3, 3000)  # tuning grid [rad/s]; the figures themselves use ab13dd
_T = np.linspace(0.0, 8.0, 8001)  # bias response grid [s]


def pidf(kp: float, ki: float, kd: float, tau: float, name: str = 'robust') -> HinfDesign:
    """Return K(s) = kp + ki/s + kd s/(τ s + 1) as a state space.

    The states are x1' = e (the integrator) and x2' = −x2/τ + e; the output is
    u = ki x1 − (kd/τ²) x2 + (kp + kd/τ) e.
    """
    for label, v in (('kp', kp), ('ki', ki), ('kd', kd), ('tau', tau)):
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f'PIDF {label} must be finite and positive, got {v!r}')
    return HinfDesign(
        name,
        np.array([[0.0, 0.0], [0.0, -1.0 / tau]]),
        np.array([[1.0], [1.0]]),
        np.array([[ki, -kd / tau**2]]),
        np.array([[kp + kd / tau]]),
        None,
    )


def reference_model(omega: float = REFERENCE_MODEL_BANDWIDTH) -> control.TransferFunction:
    """T_d(s) = ω⁴ / (s + ω)⁴: unit gain at s = 0, no overshoot."""
    if not (math.isfinite(omega) and omega > 0.0):
        raise ValueError(f'reference model bandwidth must be finite and positive, got {omega!r}')
    return control.tf([omega**4], np.poly([-omega] * 4))


def _coefficients(tf: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    """(numerator, denominator) of a SISO transfer function, leading zeros dropped."""
    num, den = (
        np.trim_zeros(np.atleast_1d(np.asarray(c[0][0], float)), 'f') for c in (tf.num, tf.den)
    )
    return num, den


def reference_model_prefilter(
    design: HinfDesign, J: float, b: float, omega: float = REFERENCE_MODEL_BANDWIDTH
) -> HinfDesign:
    """Return F = T_d / T for the loop of ``design`` on the nominal Gn (see the module notes).

    Raises ValueError if F would be unstable (K not minimum phase) or improper.
    """
    num_k, den_k = _coefficients(control.ss2tf(design.ss()))
    num_g, den_g = _coefficients(nominal_plant(J, b))
    num_l, den_l = np.polymul(num_g, num_k), np.polymul(den_g, den_k)
    num_td, den_td = _coefficients(reference_model(omega))
    # F = T_d (den_L + num_L) / num_L
    f = control.minreal(
        control.tf(np.polymul(num_td, np.polyadd(den_l, num_l)), np.polymul(den_td, num_l)),
        tol=1e-9,
        verbose=False,
    )
    num_f, den_f = _coefficients(f)
    if len(num_f) > len(den_f):
        raise ValueError(f'{design.name}: T_d / T is improper (K rolls off too fast)')
    if np.max(f.poles().real) >= 0.0:
        raise ValueError(
            f'{design.name}: T_d / T is unstable (K has a zero in the right half-plane)'
        )
    fs = control.ss(f)
    return HinfDesign('reference model', fs.A, fs.B, fs.C, fs.D, None)


def robust_design(J: float, b: float) -> HinfDesign:
    """Return the PIDF of :data:`ROBUST_GAINS` with the reference-model prefilter."""
    k = pidf(*ROBUST_GAINS)
    return HinfDesign(k.name, k.A, k.B, k.C, k.D, None, reference_model_prefilter(k, J, b))


# --------------------------------------------------------------------------- tuning
def _grid_figures(gains: np.ndarray, J: float, b: float) -> dict:
    """Return the tuner's figures of the PIDF ``gains``.

    These are the peaks and the margins at the crossings on the frequency grid, and the bias
    response from the closed loop's eigenvalues.
    """
    kp, ki, kd, tau = gains
    s = 1j * _W
    g = (1.0 / J) / (s * (s + b / J))
    k = kp + ki / s + kd * s / (tau * s + 1.0)
    loop = g * k
    sens = 1.0 / (1.0 + loop)
    mag, phase = np.abs(loop), np.unwrap(np.angle(loop))
    gc = np.flatnonzero(np.diff(np.sign(mag - 1.0)))
    pm = (np.degrees(phase[gc]) + 180.0) % 360.0
    turns = np.floor((np.degrees(phase) + 180.0) / 360.0)
    pc = np.flatnonzero(np.diff(turns))
    gm = -20.0 * np.log10(mag[pc])
    # the bias d at θ = π, θ = G S d, in states (θ, ω, x1, x2) of plant and K:
    # J ω' = −b ω + u + d, u = ki x1 − (kd/τ²) x2 + (kp + kd/τ) e, e = −θ, x1' = e,
    # x2' = −x2/τ + e; its step by the eigenvalues (fast: the tuner calls it ~10³ times)
    kf = kp + kd / tau
    a_full = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-kf / J, -b / J, ki / J, -kd / tau**2 / J],
            [-1.0, 0.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0, -1.0 / tau],
        ]
    )
    b_full = np.array([0.0, BIAS / J, 0.0, 0.0])
    lam, v = np.linalg.eig(a_full)
    beta = np.linalg.solve(v, b_full)
    # θ(t) = c V diag((e^{λt} − 1)/λ) V⁻¹ b, c = [1, 0, 0, 0]
    theta = np.real(((np.exp(np.outer(_T, lam)) - 1.0) / lam) @ (v[0, :] * beta))
    dev = np.abs(theta)

    def last_outside(band: float) -> float:
        out = np.flatnonzero(dev > band)
        return float(_T[out[-1]]) if out.size else 0.0

    return dict(
        stable=bool(np.max(lam.real) < 0.0),
        S_inf=float(np.max(np.abs(sens))),
        T_inf=float(np.max(np.abs(loop * sens))),
        KS_inf=float(np.max(np.abs(k * sens))),
        disk_margin=float(1.0 / np.max(np.abs(sens - 0.5))),
        phase_margin_deg=float(np.min(pm)) if pm.size else 0.0,
        delay_margin_s=float(np.min(np.radians(pm) / _W[gc])) if gc.size else 0.0,
        gain_margin_down_db=float(np.max(gm[gm < 0.0])) if np.any(gm < 0.0) else -math.inf,
        bias_peak_rad=float(np.max(dev)),
        bias_within_10mrad_s=last_outside(0.01),
        bias_within_1mrad_s=last_outside(0.001),
    )


def tuning_cost(log_gains: np.ndarray, J: float, b: float) -> float:
    """Return the tuner's cost of the log-gains: the time into 1 mrad of the bias response.

    Plus 1000 times the squared violation of each of :data:`TUNING_BOUNDS` (scaled to the
    bound), or 1e6 for an unstable loop.
    """
    f = _grid_figures(np.exp(log_gains), J, b)
    if not f['stable']:
        return 1e6
    upper: tuple[str, ...] = ('S_inf', 'T_inf', 'KS_inf', 'gain_margin_down_db', 'bias_peak_rad')
    upper += ('bias_within_10mrad_s',)
    penalty = 0.0
    for key, bound in TUNING_BOUNDS.items():
        excess = (f[key] - bound) if key in upper else (bound - f[key])
        penalty += max(0.0, excess / abs(bound)) ** 2
    return f['bias_within_1mrad_s'] + 1e3 * penalty


def tune_pidf(
    J: float,
    b: float,
    start: tuple[float, float, float, float] = ROBUST_GAINS,
    maxiter: int = 3000,
) -> tuple[tuple[float, float, float, float], float]:
    """Nelder-Mead on log gains from ``start``: returns (gains, cost)."""
    res = optimize.minimize(
        tuning_cost,
        np.log(np.asarray(start, dtype=np.float64)),
        args=(J, b),
        method='Nelder-Mead',
        options=dict(maxiter=maxiter, xatol=1e-7, fatol=1e-10),
    )
    kp, ki, kd, tau = (float(x) for x in np.exp(res.x))
    return (kp, ki, kd, tau), float(res.fun)
