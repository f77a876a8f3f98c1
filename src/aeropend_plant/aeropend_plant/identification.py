"""Free-swing identification of the aeropendulum (Breganon et al. 2021, Sec. 2.2).

With the motors off, the rod is pulled to a small angle and released. For small
angles the motion obeys eq. 2.7,

    theta'' + a1 theta' + a2 theta = 0,   a1 = b/J,   a2 = g (m1 l1 + m2 l2)/J,

whose characteristic roots are alpha +/- j beta (eq. 2.8), with a1 = -2 alpha and
(2 beta)^2 = 4 a2 - a1^2 (eq. 2.14). The null-input response is
A e^{alpha t} cos(beta t + phi) (eq. 2.9). The viscous friction follows as
b = a1 J (J from eq. 2.5).

Two ways of getting (alpha, beta) from the three peaks of Table 1 (:func:`from_peaks`):

``method='as_printed'``
    Eqs. 2.11-2.12 taken literally: the last two peaks only. It does not give the printed
    a1, a2 and b.
``method='two_period'`` (default)
    The first and last peak, two periods apart. It gives the printed a1 = 0.3045,
    a2 = 33.257 and b = 0.0086 to within Table 1's rounding, and so the model of eq. 2.15.

Why the printed numbers can only come from the two-period reading, with the figures:
docs/notes/breganon2021-identification.md.

``fit_free_swing`` goes further: it fits eq. 2.7 to a whole sampled swing by least
squares instead of using three samples.

numpy/scipy only; no ROS imports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from aeropend_msgs_util.checks import finite as _finite_scalar

__all__ = [
    'Identification',
    'FreeSwingFit',
    'from_peaks',
    'fit_free_swing',
    'free_response',
    'simulate_free_swing',
    'METHODS',
    'TABLE_1',
]

METHODS = ('two_period', 'as_printed')

#: Breganon 2021 Table 1: the first three peaks of the free swing, (time [s], angle [rad]).
TABLE_1 = ((0.0, 0.4267), (1.1, 0.3691), (2.18, 0.3063))


@dataclass(frozen=True)
class Identification:
    """Parameters of eq. 2.7 identified from free-swing peaks.

    alpha : real part of the characteristic roots (1/s, negative for a decaying swing)
    beta  : damped angular frequency (rad/s)
    a1    : -2 alpha (1/s), eq. 2.13
    a2    : ((2 beta)^2 + a1^2)/4 (1/s^2), eq. 2.14
    b     : a1 J, viscous friction (N m s/rad)
    method: 'two_period' or 'as_printed'
    """

    alpha: float
    beta: float
    a1: float
    a2: float
    b: float
    method: str

    @property
    def wn(self) -> float:
        """Undamped natural frequency sqrt(a2) (rad/s)."""
        return math.sqrt(self.a2)

    @property
    def zeta(self) -> float:
        """Damping ratio a1/(2 sqrt(a2))."""
        return self.a1 / (2.0 * math.sqrt(self.a2))


@dataclass(frozen=True)
class FreeSwingFit:
    """Least-squares fit of eq. 2.7 to a sampled free swing.

    a1, a2            : coefficients of eq. 2.7 (1/s, 1/s^2)
    theta0, omega0    : fitted state (rad, rad/s) at the first sample t[0]
    offset            : fitted constant angle offset (rad); 0.0 unless fit_offset=True
    b                 : a1 J (N m s/rad) when J was given, else None
    alpha, beta       : -a1/2 and sqrt(a2 - a1^2/4) (nan if overdamped), eq. 2.8
    rms               : residual RMS (rad)
    a1_std, a2_std    : linearised standard errors from the Jacobian, with the noise
                        level estimated from the residuals; nan if singular.
                        Meaningful for loss='linear' only.
    success, nfev     : optimiser status
    """

    a1: float
    a2: float
    theta0: float
    omega0: float
    offset: float
    b: float | None
    alpha: float
    beta: float
    rms: float
    a1_std: float
    a2_std: float
    success: bool
    nfev: int

    def as_dict(self) -> dict:
        """Return the fields as a plain dict."""
        return dict(self.__dict__)


def from_peaks(t0, y0, t1, y1, t2, y2, J, *, method: str = 'two_period') -> Identification:
    """Identify eq. 2.7 from three consecutive positive peaks of a free swing (Sec. 2.2).

    Parameters
    ----------
    t0, t1, t2 : peak times (s), strictly increasing
    y0, y1, y2 : peak angles (rad), positive
    J          : moment of inertia (kg m^2), eq. 2.5, positive
    method     : 'two_period' (default): alpha = ln(y2/y0)/(t2 - t0),
                 beta = 2 pi/T, T = (t2 - t0)/2. This reading gives the printed
                 a1 = 0.3045, a2 = 33.257, b = 0.0086.
                 'as_printed': eqs. 2.11-2.12 literally,
                 alpha = ln(y1/y2)/(t1 - t2), beta = 2 pi/(t2 - t1).

    Both methods then use a1 = -2 alpha (eq. 2.13), a2 = ((2 beta)^2 + a1^2)/4
    (eq. 2.14) and b = a1 J.

    Raises ValueError naming the offending argument for non-finite values,
    non-positive peaks or J, non-increasing times, an unknown method, and for a
    growing swing (y2 > y0 for 'two_period', y2 > y1 for 'as_printed'). A passive
    pendulum cannot have growing peaks, so they mean the data are wrong.
    """
    if method not in METHODS:
        raise ValueError(f'method must be one of {METHODS}, got {method!r}')
    vals = {}
    for name, v in (
        ('t0', t0),
        ('y0', y0),
        ('t1', t1),
        ('y1', y1),
        ('t2', t2),
        ('y2', y2),
        ('J', J),
    ):
        vals[name] = _finite_scalar(name, v)
    for name in ('y0', 'y1', 'y2', 'J'):
        if vals[name] <= 0.0:
            raise ValueError(f'{name} must be positive, got {vals[name]!r}')
    if not vals['t1'] > vals['t0']:
        raise ValueError(f't1 must be greater than t0 (t0={vals["t0"]}, t1={vals["t1"]})')
    if not vals['t2'] > vals['t1']:
        raise ValueError(f't2 must be greater than t1 (t1={vals["t1"]}, t2={vals["t2"]})')
    t0, y0, t1, y1, t2, y2, J = (vals[k] for k in ('t0', 'y0', 't1', 'y1', 't2', 'y2', 'J'))

    if method == 'two_period':
        if y2 > y0:
            raise ValueError(f'y2 must not exceed y0 for a decaying free swing (y0={y0}, y2={y2})')
        alpha = math.log(y2 / y0) / (t2 - t0)
        beta = 2.0 * math.pi / ((t2 - t0) / 2.0)
    else:  # as_printed: eqs. 2.11 and 2.12
        if y2 > y1:
            raise ValueError(f'y2 must not exceed y1 for a decaying free swing (y1={y1}, y2={y2})')
        alpha = math.log(y1 / y2) / (t1 - t2)
        beta = 2.0 * math.pi / (t2 - t1)
    a1 = -2.0 * alpha  # eq. 2.13
    a2 = ((2.0 * beta) ** 2 + a1**2) / 4.0  # eq. 2.14
    return Identification(alpha=alpha, beta=beta, a1=a1, a2=a2, b=a1 * J, method=method)


def free_response(a1: float, a2: float, theta0: float, omega0: float, tau) -> np.ndarray:
    """Analytic null-input response of eq. 2.7 at times tau (s) after the initial state.

    theta(tau) = e^{-s tau} [theta0 C(tau) + (omega0 + s theta0) S(tau)], s = a1/2,
    with d = a2 - s^2 and
      d > 0 (underdamped, eq. 2.9): C = cos(w tau), S = sin(w tau)/w, w = sqrt(d);
      d < 0 (overdamped):           C = cosh(k tau), S = sinh(k tau)/k, k = sqrt(-d);
      d = 0 (critical):             C = 1, S = tau.
    """
    tau = np.asarray(tau, dtype=float)
    s = 0.5 * a1
    d = a2 - s * s
    scale = max(abs(a2), s * s, 1e-300)
    if abs(d) <= 1e-12 * scale:
        c = np.ones_like(tau)
        sn = tau.copy()
    elif d > 0:
        w = math.sqrt(d)
        c = np.cos(w * tau)
        sn = np.sin(w * tau) / w
    else:
        k = math.sqrt(-d)
        # e^{-s tau} cosh(k tau) written with decaying exponentials to avoid overflow
        ep = np.exp((k - s) * tau)
        em = np.exp((-k - s) * tau)
        return 0.5 * (theta0 * (ep + em) + (omega0 + s * theta0) * (ep - em) / k)
    return np.exp(-s * tau) * (theta0 * c + (omega0 + s * theta0) * sn)


def simulate_free_swing(
    a1: float,
    a2: float,
    theta0: float,
    t,
    noise_std: float = 0.0,
    seed=None,
    *,
    omega0: float = 0.0,
) -> np.ndarray:
    """Free-swing trace of eq. 2.7 (analytic solution) sampled at t, for tests.

    The rod is released at t[0] from theta0 with velocity omega0 (default 0, at rest).
    Adds i.i.d. Gaussian noise of standard deviation noise_std (rad) drawn from
    numpy.random.default_rng(seed).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError('t must be a non-empty 1-D array')
    if not np.all(np.isfinite(t)):
        raise ValueError('t must be finite')
    for name, v in (
        ('a1', a1),
        ('a2', a2),
        ('theta0', theta0),
        ('omega0', omega0),
        ('noise_std', noise_std),
    ):
        _finite_scalar(name, v)
    if noise_std < 0:
        raise ValueError(f'noise_std must be >= 0, got {noise_std!r}')
    y = free_response(float(a1), float(a2), float(theta0), float(omega0), t - t[0])
    if noise_std > 0:
        y = y + np.random.default_rng(seed).normal(0.0, noise_std, size=t.shape)
    return y


def _validate_trace(t, theta):
    t = np.asarray(t, dtype=float)
    theta = np.asarray(theta, dtype=float)
    if t.ndim != 1:
        raise ValueError(f't must be 1-D, got shape {t.shape}')
    if theta.ndim != 1:
        raise ValueError(f'theta must be 1-D, got shape {theta.shape}')
    if t.size != theta.size:
        raise ValueError(f't and theta must have the same length ({t.size} != {theta.size})')
    if t.size < 10:
        raise ValueError(f't and theta need at least 10 samples, got {t.size}')
    if not np.all(np.isfinite(t)):
        raise ValueError('t must be finite (contains NaN or inf)')
    if not np.all(np.isfinite(theta)):
        raise ValueError('theta must be finite (contains NaN or inf)')
    if not np.all(np.diff(t) > 0):
        raise ValueError('t must be strictly increasing')
    return t, theta


def _frequency_guess(tau, y):
    """Return the dominant angular frequency of y.

    The peak of a zero-padded Hann-windowed FFT, after resampling onto a uniform grid
    (np.interp), with parabolic peak interpolation.
    """
    n = tau.size
    tu = np.linspace(tau[0], tau[-1], n)
    yu = np.interp(tu, tau, y)
    yu = yu - yu.mean()
    dt = tu[1] - tu[0]
    nfft = 1 << int(math.ceil(math.log2(8 * n)))
    spec = np.abs(np.fft.rfft(yu * np.hanning(n), nfft))
    k = int(np.argmax(spec[1:]) + 1)
    if 1 <= k < spec.size - 1:
        a, b_, c = spec[k - 1], spec[k], spec[k + 1]
        den = a - 2 * b_ + c
        shift = 0.5 * (a - c) / den if den != 0 else 0.0
    else:
        shift = 0.0
    return 2.0 * math.pi * (k + shift) / (nfft * dt)


def _decay_guess(tau, y, w):
    """Return the best exponential decay s for A e^{-s tau} cos(w tau + phi) on a grid.

    The amplitudes (and an offset) are solved linearly for every grid point.
    """
    T = tau[-1] - tau[0]
    grid = np.concatenate([[0.0], np.geomspace(0.01 / T, 50.0 / T, 60)])
    best, best_cost = 0.0, np.inf
    for s in grid:
        e = np.exp(-s * tau)
        A = np.column_stack([e * np.cos(w * tau), e * np.sin(w * tau), np.ones_like(tau)])
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        cost = float(np.sum((A @ coef - y) ** 2))
        if cost < best_cost:
            best, best_cost = s, cost
    return best


def fit_free_swing(
    t, theta, J=None, *, fit_offset: bool = False, loss: str = 'linear', f_scale: float = 1.0
) -> FreeSwingFit:
    """Least-squares fit of eq. 2.7, theta'' + a1 theta' + a2 theta = 0, to a sampled swing.

    The model is the analytic null-input response (eq. 2.9 in the underdamped case,
    see free_response) from the state (theta0, omega0) at t[0]. The free parameters
    are (a1, a2, theta0, omega0), plus a constant offset if fit_offset=True, for an
    encoder whose zero is not exactly the hanging position. Starting values come from
    the FFT frequency and a decay grid search, and the fit runs
    scipy.optimize.least_squares (trf) with a1 >= 0 and a2 > 0. Gaussian noise needs
    no special treatment (least squares is its maximum-likelihood estimator). For
    outliers, pass loss='soft_l1' or 'huber' and set f_scale to about the noise level
    in rad.

    Only the small-angle regime of eq. 2.7 is modelled. A wide swing (sin theta !=
    theta) biases a2 low.

    Returns a FreeSwingFit. b = a1 J when J is given (J > 0, kg m^2), else None.
    Raises ValueError for mismatched lengths, fewer than 10 samples, non-finite
    values, non-increasing t, or a bad J.
    """
    t, theta = _validate_trace(t, theta)
    if J is not None:
        J = _finite_scalar('J', J)
        if J <= 0:
            raise ValueError(f'J must be positive, got {J!r}')
    if loss not in ('linear', 'soft_l1', 'huber', 'cauchy', 'arctan'):
        raise ValueError(f'loss not supported: {loss!r}')
    f_scale = _finite_scalar('f_scale', f_scale)
    if f_scale <= 0:
        raise ValueError(f'f_scale must be positive, got {f_scale!r}')

    tau = t - t[0]
    n_off = 1 if fit_offset else 0

    def model(p):
        y = free_response(p[0], p[1], p[2], p[3], tau)
        return y + p[4] if fit_offset else y

    def resid(p):
        return model(p) - theta

    # Initial guesses. Take the velocity at t[0] from a local quadratic fit.
    w0 = _frequency_guess(tau, theta)
    s0 = _decay_guess(tau, theta, w0)
    m = min(tau.size, 7)
    pc = np.polyfit(tau[:m], theta[:m], 2)
    off0 = float(np.mean(theta[-max(tau.size // 10, 1) :])) if fit_offset else 0.0
    th00 = float(pc[2]) - off0
    om00 = float(pc[1])

    lb = [0.0, 1e-12, -np.inf, -np.inf] + [-np.inf] * n_off
    ub = [np.inf] * (4 + n_off)
    starts = []
    for wf in (1.0, 0.97, 1.03):
        w = w0 * wf
        starts.append([2 * s0, w * w + s0 * s0, th00, om00] + [off0] * n_off)
    best = None
    for x0 in starts:
        x0 = np.clip(np.array(x0, dtype=float), np.array(lb) + 1e-12, None)
        res = least_squares(
            resid,
            x0,
            bounds=(lb, ub),
            method='trf',
            x_scale='jac',
            loss=loss,
            f_scale=f_scale,
            xtol=1e-12,
            ftol=1e-12,
            gtol=1e-12,
            max_nfev=2000,
        )
        if best is None or res.cost < best.cost:
            best = res
    assert best is not None  # (at least one start)
    p = best.x
    r = resid(p)
    rms = float(np.sqrt(np.mean(r**2)))
    dof = max(tau.size - p.size, 1)
    try:
        Jac = best.jac
        cov = np.linalg.inv(Jac.T @ Jac) * float(np.sum(r**2)) / dof
        a1_std, a2_std = float(np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1]))
    except np.linalg.LinAlgError:
        a1_std = a2_std = float('nan')
    a1, a2 = float(p[0]), float(p[1])
    d = a2 - a1 * a1 / 4.0
    return FreeSwingFit(
        a1=a1,
        a2=a2,
        theta0=float(p[2]),
        omega0=float(p[3]),
        offset=float(p[4]) if fit_offset else 0.0,
        b=a1 * J if J is not None else None,
        alpha=-a1 / 2.0,
        beta=math.sqrt(d) if d > 0 else float('nan'),
        rms=rms,
        a1_std=a1_std,
        a2_std=a2_std,
        success=bool(best.success),
        nfev=int(best.nfev),
    )
