"""The state-dependent switching law of Yamanaka et al. (2024), Theorem 3 (eq. 12-14).

And the controller that runs it at each sample: velocity estimate, integral state,
hysteresis, bumpless transfer.

Switching law (Theorem 3, eq. 12-14)
------------------------------------
B̄(α) = B0 g(α) with B0 = [0, 1, 0]ᵀ and g(α) = 1/I > 0 (eq. 13), so the unknown B̄(α) in
eq. 12 can be replaced by the constant B0 (eq. 14)::

    σ = argmin*_i f_i(x̂),   f_i(x̂) = −x̂ᵀ P B0 K_i x̂,   u = u0 − K_σ x̂,

argmin* the smallest index among the minimizers. σ is reported 1-based, as in the paper's
figures. u0 (eq. 16) = −g(−m1 L1 + m2 L2) sin θ0 = k_g sin θ0 = 0.0716 N m nominal.

Steady-state switching. Theorem 3 is a regulation result (r0 = 0, equilibrium x̂ = 0).
With r0 ≠ 0 the equilibrium x̂_ss = [r0, 0, ξ_ss] is not 0, the law is evaluated on x̂
itself, and it can keep switching at the equilibrium (a discrete sliding motion between
two gains, torque ripple ≈ |(K_i − K_j) x̂_ss|). ``hysteresis`` in
:class:`SwitchedController` trades that against the decay guarantee.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from aeropend_msgs_util.checks import finite as _finite
from aeropend_msgs_util.checks import positive as _positive

from ._checks import _as_P

if TYPE_CHECKING:
    from .lmi import SwitchedDesign


#: Eq. 13.
B0 = np.array([[0.0], [1.0], [0.0]])


# ----------------------------------------------------------------- switching law
def switching_functions(x, P, gains, b0=None) -> np.ndarray:
    """Eq. 14: f_i(x̂) = −x̂ᵀ P B0 K_i x̂ for every i (B0 defaults to [0, 1, 0]ᵀ)."""
    x = np.asarray(x, dtype=float).ravel()
    Bv = (B0 if b0 is None else np.asarray(b0, dtype=float)).ravel()
    s = float(x @ np.asarray(P, dtype=float) @ Bv)
    return -s * (np.asarray(gains, dtype=float) @ x)


def switching_index(
    f: np.ndarray, current: int | None = None, band: float = 0.0, V: float = 0.0
) -> int:
    """0-based σ from the switching functions ``f``.

    band = 0: argmin with the smallest index among ties (eq. 12's argmin*). band > 0:
    keep ``current`` unless some index beats it by more than band·V (V = x̂ᵀPx̂); then
    move to the smallest-index minimizer.
    """
    i_min = int(np.argmin(f))  # numpy returns the first (smallest) minimizer
    if band <= 0.0 or current is None:
        return i_min
    return i_min if f[current] - f[i_min] > band * V else current


def filtered_derivative(omega_hat, d, tau: float, dt: float, method: str):
    """Return the next velocity estimate from the angle's increment ``d`` over one sample.

    The filtered derivative s/(τ s + 1), discretized by backward Euler (``'backward'``) or
    Tustin (``'tustin'``). Floats or arrays alike (``simulation.batch`` runs it over many
    cases), the same operations either way.
    """
    if method == 'backward':
        return (tau * omega_hat + d) / (tau + dt)
    return ((2 * tau - dt) * omega_hat + 2 * d) / (2 * tau + dt)


class SwitchedController:
    """Eq. 12/14 switched state feedback with integral action, u = u0 − K_σ x̂.

    ``SwitchedController(design)`` or ``SwitchedController(gains=..., P=..., u0=...,
    theta0=...)``. ``step(theta, omega, r)`` takes the *absolute* angle θ and reference r
    (rad) and returns (u, σ): the commanded torque (not clamped: the actuator does that)
    and the 1-based gain index.

    * x̂ = [θ − θ0, θ', ξ]; r0 = r − θ0 (how the reference enters: ``switched.polytope``).
    * Velocity: the encoder gives θ only. If ``omega`` is None it is estimated:
      ``velocity_method='backward'`` (default) is the backward-Euler discretization of
      s/(τ s + 1): ω̂_k = (τ ω̂_{k−1} + θ_k − θ_{k−1})/(τ + dt); τ = ``velocity_tau``
      (default 0: the plain backward difference, half a sample late). ``'tustin'`` is the
      bilinear discretization of the same filter (needs τ > 0). ω̂ starts at 0.
    * Integrator: ``'forward'`` (default) forward Euler, ξ_{k+1} = ξ_k + dt (x1_k − r0_k),
      u_k uses ξ_k (strictly causal); ``'trapezoid'``: ξ_k = ξ_{k−1} + dt/2 (e_k + e_{k−1}),
      u_k uses ξ_k. ξ starts at 0.
    * Anti-windup (ours; the paper has none): conditional integration, as the H∞
      controller's (``hinf.DiscreteController.step``). ``step(..., limited=±1)`` says the
      actuator did not deliver the last command, short upwards (+1) or downwards (−1):
      this sample's integration is skipped if it would move the output further that way
      (−K_σ,3 dt e of that sign); one back out of the limit is taken as usual.
      ``u_limits = (lo, hi)`` bounds the output itself to what the motors can give (a
      standby controller's output must never leave it: issue 26 saw one at 369.9 N m),
      and at a bound the integration is conditioned the same way. With neither, the law
      is the paper's, operation for operation.
    * Hysteresis (``hysteresis`` = band ≥ 0, dimensionless): keep the current σ unless
      another index lowers f by more than band·V(x̂), V = x̂ᵀPx̂ — f is quadratic in x̂, so
      the band scales with the state like f does and the rule is scale-invariant. 0 is
      the paper's law exactly (smallest index on ties). Cost: the guaranteed decay rate
      (r0 = 0) drops to β − g_max·band, ``lmi.hysteresis_decay_bound``.
    """

    def __init__(
        self,
        design: SwitchedDesign | None = None,
        *,
        gains=None,
        P=None,
        B0=None,
        u0: float | None = None,
        theta0: float | None = None,
        hysteresis: float = 0.0,
        dt: float = 1e-3,
        velocity_tau: float = 0.0,
        velocity_method: str = 'backward',
        integrator: str = 'forward',
        u_limits: tuple[float, float] | None = None,
    ):
        if design is not None:
            if gains is not None or P is not None:
                raise ValueError('give a design or gains + P, not both')
            gains, P = design.gains, design.P
            u0 = design.u0 if u0 is None else u0
            theta0 = design.theta0 if theta0 is None else theta0
        if gains is None or P is None:
            raise ValueError('need a design, or both gains and P')
        K = np.asarray(gains, dtype=float)
        if K.ndim != 2 or K.shape[0] < 1 or not np.all(np.isfinite(K)):
            raise ValueError(f'gains must be a finite N x n array, got shape {K.shape}')
        n = K.shape[1]
        self.P = _as_P(P, n)
        self.K = K
        Bv = B0 if B0 is not None else np.eye(n)[:, 1:2]
        Bv = np.asarray(Bv, dtype=float).reshape(-1)
        if Bv.shape != (n,) or not np.all(np.isfinite(Bv)):
            raise ValueError(f'B0 must be a finite {n}-vector, got {Bv!r}')
        if n != 3:
            raise ValueError(f'the aeropendulum state has 3 elements, got gains with {n}')
        self.B0 = Bv
        if u0 is None or theta0 is None:
            raise ValueError('u0 and theta0 are needed (eq. 16 and the operating point)')
        self.u0, self.theta0 = _finite('u0', u0), _finite('theta0', theta0)
        self.hysteresis = _finite('hysteresis', hysteresis)
        if self.hysteresis < 0.0:
            raise ValueError(f'hysteresis must be >= 0, got {hysteresis}')
        self.dt = _positive('dt', dt)
        self.velocity_tau = _finite('velocity_tau', velocity_tau)
        if self.velocity_tau < 0.0:
            raise ValueError(f'velocity_tau must be >= 0, got {velocity_tau}')
        if velocity_method not in ('backward', 'tustin'):
            raise ValueError(
                f"velocity_method must be 'backward' or 'tustin', got {velocity_method!r}"
            )
        if velocity_method == 'tustin' and self.velocity_tau <= 0.0:
            raise ValueError(
                'the Tustin derivative needs velocity_tau > 0 (its pole is at -1 for tau = 0)'
            )
        if integrator not in ('forward', 'trapezoid'):
            raise ValueError(f"integrator must be 'forward' or 'trapezoid', got {integrator!r}")
        self.velocity_method, self.integrator = velocity_method, integrator
        if u_limits is not None:
            lo, hi = (_finite('u_limits', v) for v in u_limits)
            if not lo < hi:
                raise ValueError(f'u_limits must be (lo, hi) with lo < hi, got {u_limits!r}')
            u_limits = (lo, hi)
        self.u_limits = u_limits
        # plain-float copies for the 1 kHz loop
        self._K = [tuple(float(v) for v in row) for row in K]
        self._c = tuple(float(v) for v in self.P @ Bv)  # P B0, so s = x̂ᵀ P B0
        self._P = [tuple(float(v) for v in row) for row in self.P]
        self.reset()

    def reset(self) -> None:
        """Forget the run: integral state, velocity estimate, σ and the last samples."""
        self.xi = 0.0
        self.omega_hat = 0.0
        self.sigma: int | None = None  # 0-based internally
        self._theta_prev: float | None = None
        self._e_prev: float | None = None
        self.last_state = (0.0, 0.0, 0.0)
        self.last_f: tuple[float, ...] = ()
        self._last_u = 0.0
        self._at_bound = 0  # +1/-1: the last output was at the upper/lower u_limit

    def _law(self, x, current: int | None):
        """Evaluate eq. 12/14 at x̂ = x: return (σ, f, K x̂), σ 0-based.

        σ is the smallest index among the minimizers of f_i = −x̂ᵀ P B0 K_i x̂; with a
        hysteresis band the ``current`` σ is kept unless another gain lowers f by more than
        band·x̂ᵀPx̂.
        """
        x1, x2, xi = x
        s = self._c[0] * x1 + self._c[1] * x2 + self._c[2] * xi
        kx = [k[0] * x1 + k[1] * x2 + k[2] * xi for k in self._K]
        f = [-s * v for v in kx]
        i_min = 0
        for i in range(1, len(f)):  # strict < keeps the first of equal minimizers
            if f[i] < f[i_min]:
                i_min = i
        if self.hysteresis > 0.0 and current is not None:
            V = sum(x[a] * self._P[a][b] * x[b] for a in range(3) for b in range(3))
            if f[current] - f[i_min] <= self.hysteresis * V:
                return current, f, kx
        return i_min, f, kx

    def track(self, u_applied: float) -> None:
        """Track the torque that really drove the plant (bumpless transfer).

        Set ξ so that the last output u0 − K_σ x̂ would have been ``u_applied``: a no-op
        when it was our own output.

        σ depends on ξ through the switching law, so a ξ solved for the old σ may make the
        law pick another gain, whose output is far from u_applied when x̂ is large. For
        each gain i the ξ_i giving u_applied is solved, and the one the law itself would
        pick at (x1, x2, ξ_i) is taken (the nearest such ξ_i if several); if none is
        self-consistent, the ξ_i whose law-chosen output lands closest to u_applied.
        Near the switching surface the paper's law (no hysteresis) may have no consistent
        gain at all: it reaches the equilibrium torque only by chattering between gains,
        and no single-sample transfer is bumpless; a hysteresis band restores one.
        """
        if self.sigma is None:
            return
        u_applied = self._bounded(_finite('u_applied', u_applied))
        if u_applied == self._last_u:
            return
        x1, x2, xi_last = self.last_state
        increment = self.xi - xi_last  # the integration done after the last output
        best = None
        for i, (k1, k2, k3) in enumerate(self._K):
            if k3 == 0.0:
                continue
            xi = (self.u0 - k1 * x1 - k2 * x2 - u_applied) / k3
            j, _, kx = self._law((x1, x2, xi), i)
            u_j = self.u0 - kx[j]
            key = (j != i, abs(u_j - u_applied) if j != i else abs(xi - xi_last))
            if best is None or key < best[0]:
                best = (key, xi, j)
        if best is None:
            return
        _, xi, sigma = best
        self.xi = xi + increment
        self.sigma = sigma
        self.last_state = (x1, x2, xi)
        self._last_u = u_applied

    def _velocity(self, theta: float) -> float:
        if self._theta_prev is None:
            self._theta_prev = theta
            return self.omega_hat
        w = filtered_derivative(
            self.omega_hat,
            theta - self._theta_prev,
            self.velocity_tau,
            self.dt,
            self.velocity_method,
        )
        self._theta_prev = theta
        self.omega_hat = w
        return w

    def _bounded(self, u: float) -> float:
        if self.u_limits is None:
            return u
        return min(max(u, self.u_limits[0]), self.u_limits[1])

    def _integrate(self, increment: float, k3: float, limited: int) -> None:
        """Add ``increment`` to ξ, unless that drives the output further into its limit.

        Conditional integration (the anti-windup of the class docstring): not when it moves
        the output (−k3 ξ) further the ``limited`` way.
        """
        if not limited or -k3 * increment * limited <= 0.0:
            self.xi += increment

    def step(
        self, theta: float, omega: float | None, r: float, limited: int = 0
    ) -> tuple[float, int]:
        """Run one sample: return (u, σ), σ 1-based.

        Parameters
        ----------
        theta : float
            The measured angle, rad.
        omega : float or None
            The measured velocity, rad/s; None: the filtered-derivative estimate.
        r : float
            The reference (absolute angle), rad.
        limited : int
            +1 (−1) if the actuator fell short of the last command upwards (downwards), 0
            otherwise: the anti-windup of the class docstring.
        """
        theta, r = _finite('theta', theta), _finite('r', r)
        w_est = self._velocity(theta)
        w = w_est if omega is None else _finite('omega', omega)
        x1 = theta - self.theta0
        e = x1 - (r - self.theta0)  # ξ' = x1 − r0 = θ − r
        if self.integrator == 'trapezoid':
            if self._e_prev is not None:
                # (σ and bound of the last sample: this one's follow from the new ξ)
                k3 = self._K[self.sigma][2] if self.sigma is not None else 0.0
                self._integrate(0.5 * self.dt * (e + self._e_prev), k3, limited or self._at_bound)
            self._e_prev = e
        x = (x1, w, self.xi)
        sigma, f, kx = self._law(x, self.sigma)
        self.sigma = sigma
        u = self.u0 - kx[sigma]
        if self.u_limits is not None:
            bounded = self._bounded(u)
            # at a bound: the output cannot go further that way
            self._at_bound = 0 if bounded == u else (1 if u > bounded else -1)
            limited, u = self._at_bound or limited, bounded
        if self.integrator == 'forward':
            self._integrate(self.dt * e, self._K[sigma][2], limited)
        self.last_state, self.last_f = x, tuple(f)
        self._last_u = u
        return u, sigma + 1
