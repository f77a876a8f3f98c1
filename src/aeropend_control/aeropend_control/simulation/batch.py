"""Closed loops over a batch of cases at once (ROS-free).

One numpy expression per step for every case, each case a rig of its own.

The one-case loop (:func:`aeropend_control.simulation.simulate` with a
``switched.SwitchedController`` or a ``hinf.FeedbackLinearizedHinf``) stays the
reference; the batch is the same arithmetic on arrays:

- the plant is ``aeropend_plant.model.rk4_step`` itself (eq. 1 of Yamanaka 2024, RK4, the
  same substeps, torque held over a sample), given arrays of k_g, b, J and ``np.sin``;
- the actuator is the motor node's ``passthrough`` clamp to [0, τ_max] (the counterweight
  rig's only propeller) or none (``ideal``);
- the controllers repeat their one-case steps operation for operation: the switched law
  of eq. 12/14 with its velocity estimate, integrator and hysteresis
  (:class:`BatchSwitched`), feedback linearization with a discrete H∞ controller and its
  reference prefilter (:class:`BatchHinf`). Sums run in a fixed order of Python loops
  over the few states, never through BLAS, whose blocking could depend on the batch size:
  so a case's result does not depend on which cases share its batch.

Elementwise IEEE arithmetic in the same order gives the same bits, so a batch equals the
one-case runs wherever numpy's ``sin`` equals ``math.sin`` (everywhere on this machine);
the tests hold it to 1e-12 on every corner of the sweep.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from aeropend_plant.model import rk4_step

from .. import hinf
from ..switched.law import SwitchedController, filtered_derivative

# The plant's rk4_step, typed for one case, runs unchanged on arrays of cases (the same
# operations in the same order: aeropend_plant.model); typed here for what it gets.
_rk4_step_batch = cast(Callable[..., tuple[np.ndarray, np.ndarray]], rk4_step)


@dataclass(frozen=True)
class RigArrays:
    """k_g, b, J (and τ_max) of each case, shape (N,): what the plant model reads."""

    k_g: np.ndarray
    b: np.ndarray
    J: np.ndarray
    tau_max: np.ndarray

    @classmethod
    def of(cls, rigs: Sequence) -> RigArrays:
        """Collect the arrays of a sequence of rigs (``aeropend_plant.rig.Rig``).

        A rig without ``tau_max`` gets infinity there. ValueError for no rig, or a rig
        with a ``motor_lag`` (the batch's plant is ``rk4_step``, without the lag).
        """
        if not rigs:
            raise ValueError('a batch needs at least one rig')
        lagged = sorted({r.name for r in rigs if getattr(r, 'motor_lag', 0.0)})
        if lagged:
            raise ValueError(
                f'a batch does not model a thrust lag (rig motor_lag of {lagged}): run '
                f'those cases one by one (simulation.simulate)'
            )
        tau = [r.tau_max if r.tau_max is not None else math.inf for r in rigs]
        k_g, b, J = (
            np.array([getattr(r, k) for r in rigs], dtype=np.float64) for k in ('k_g', 'b', 'J')
        )
        return cls(k_g, b, J, np.array(tau, dtype=np.float64))

    def __len__(self) -> int:
        return self.k_g.size


class BatchSwitched:
    """:class:`switched.SwitchedController` over N cases (one design, N states)."""

    def __init__(self, controller: SwitchedController, n: int) -> None:
        c = controller
        self.K, self.c, self.P = c._K, c._c, c._P
        self.u0, self.theta0, self.dt = c.u0, c.theta0, c.dt
        self.hysteresis, self.tau = c.hysteresis, c.velocity_tau
        self.velocity_method, self.integrator = c.velocity_method, c.integrator
        self.xi = np.zeros(n)
        self.omega_hat = np.zeros(n)
        self.sigma: np.ndarray | None = None  # 0-based
        self.theta_prev: np.ndarray | None = None
        self.e_prev: np.ndarray | None = None
        self._rows = np.arange(n)

    def _velocity(self, theta: np.ndarray) -> np.ndarray:
        if self.theta_prev is None:
            self.theta_prev = theta
            return self.omega_hat
        w = filtered_derivative(
            self.omega_hat, theta - self.theta_prev, self.tau, self.dt, self.velocity_method
        )
        self.theta_prev = theta
        self.omega_hat = w
        return w

    def step(self, theta: np.ndarray, r: float) -> np.ndarray:
        """Run one sample of every case: the torques u (N,) for angles θ (N,) and r."""
        w = self._velocity(theta)
        x1 = theta - self.theta0
        e = x1 - (r - self.theta0)
        if self.integrator == 'trapezoid':
            if self.e_prev is not None:
                self.xi = self.xi + 0.5 * self.dt * (e + self.e_prev)
            self.e_prev = e
        xi = self.xi
        c = self.c
        s = c[0] * x1 + c[1] * w + c[2] * xi
        kx = np.stack([k[0] * x1 + k[1] * w + k[2] * xi for k in self.K], axis=1)
        f = -s[:, None] * kx
        i_min = np.argmin(f, axis=1)  # the smallest index among equal minima
        if self.hysteresis > 0.0 and self.sigma is not None:
            x = (x1, w, xi)
            V: float | np.ndarray = 0.0
            for a in range(3):
                for b in range(3):
                    V = V + x[a] * self.P[a][b] * x[b]
            keep = f[self._rows, self.sigma] - f[self._rows, i_min] <= self.hysteresis * V
            sigma = np.where(keep, self.sigma, i_min)
        else:
            sigma = i_min
        self.sigma = sigma
        u = self.u0 - kx[self._rows, sigma]
        if self.integrator == 'forward':
            self.xi = self.xi + self.dt * e
        return u


class _StateSpace:
    """:class:`hinf.DiscreteController` (no anti-windup) over N cases."""

    def __init__(self, controller: hinf.DiscreteController, n: int) -> None:
        self.A = [[float(v) for v in row] for row in controller._a]
        self.B = [float(v) for v in controller._b]
        self.C = [float(v) for v in controller._c]
        self.D = controller._d
        self.x = [np.zeros(n) for _ in self.B]

    def _dot(self, row, x):
        # the one-case ``c @ x`` sums in index order; so does this
        out = row[0] * x[0]
        for j in range(1, len(x)):
            out = out + row[j] * x[j]
        return out

    def step(self, e: np.ndarray) -> np.ndarray:
        u = self._dot(self.C, self.x) + self.D * e
        self.x = [self._dot(self.A[i], self.x) + self.B[i] * e for i in range(len(self.x))]
        return u


class BatchHinf:
    """:class:`hinf.FeedbackLinearizedHinf` over N cases.

    τ = k_g sin θ + K(z)(F(z) r − θ), the nominal k_g and one design for every case.
    """

    def __init__(self, loop: hinf.FeedbackLinearizedHinf, n: int) -> None:
        self.k_g, self.dt = loop.k_g, loop.dt
        self.K = _StateSpace(loop.K, n)
        # the prefilter sees one r for all cases: a copy of the one-case one runs once
        self.F = copy.deepcopy(loop.F)

    def step(self, theta: np.ndarray, r: float) -> np.ndarray:
        """Run one sample of every case: the torques τ (N,) for angles θ (N,) and r."""
        return self.k_g * np.sin(theta) + self.K.step(self.F.step(r) - theta)


def batch_controller(controller, n: int):
    """Return the batch form of a one-case controller, fresh.

    The controller is a ``SwitchedController`` or a ``FeedbackLinearizedHinf``; TypeError
    otherwise.
    """
    if isinstance(controller, SwitchedController):
        return BatchSwitched(controller, n)
    if isinstance(controller, hinf.FeedbackLinearizedHinf):
        return BatchHinf(controller, n)
    raise TypeError(f'no batch form of {type(controller).__name__}')


@dataclass
class BatchResult:
    """Samples k = 0 … n−1 at t_k = k dt of every case.

    θ_k (shape (N, n)) as the controller saw it, and the reference r_k (shape (n,), the
    same for every case).
    """

    t: np.ndarray
    theta: np.ndarray
    r: np.ndarray


def simulate(
    rigs: RigArrays,
    controller,
    reference_fn: Callable[[float], float],
    t_final: float,
    dt: float,
    theta_init: float = 0.0,
    *,
    substeps: int = 10,
    actuator: str = 'motor',
) -> BatchResult:
    """Run every case of ``rigs`` in closed loop, as :func:`.closed_loop.simulate` runs one.

    Parameters
    ----------
    rigs : RigArrays
        The cases.
    controller : BatchSwitched or BatchHinf
        From :func:`batch_controller`: each case gets its own state.
    reference_fn : callable
        r(t), rad, the same for every case.
    t_final, dt : float
        The run's length and sample time, s.
    theta_init : float
        The angle every case starts at, at rest.
    substeps : int
        RK4 steps per sample.
    actuator : {'motor', 'ideal'}
        ``'motor'``: the command clamped to [0, τ_max] (needs a finite τ_max per case);
        ``'ideal'``: unchanged.

    Returns
    -------
    BatchResult
    """
    if actuator not in ('motor', 'ideal'):
        raise ValueError(f"actuator must be 'motor' or 'ideal', got {actuator!r}")
    if actuator == 'motor' and not np.all(np.isfinite(rigs.tau_max)):
        raise ValueError(
            'the batch has the passthrough motor only (one propeller, clamped '
            'to [0, tau_max]): rigs with a voltage model need actuator=ideal'
        )
    if not (math.isfinite(dt) and dt > 0 and math.isfinite(t_final) and t_final > 0):
        raise ValueError(f'dt and t_final must be > 0, got {dt!r}, {t_final!r}')
    if abs(dt - controller.dt) > 1e-12 * dt:
        raise ValueError(f'dt {dt} differs from the controller dt {controller.dt}')
    n_cases, n = len(rigs), int(round(t_final / dt))
    theta = np.full(n_cases, float(theta_init))
    omega = np.zeros(n_cases)
    history = np.empty((n_cases, n))
    rr = np.empty(n)
    h = dt / substeps
    clamp = actuator == 'motor'
    for k in range(n):
        r = reference_fn(k * dt)
        u = controller.step(theta, r)
        tau = np.minimum(np.maximum(u, 0.0), rigs.tau_max) if clamp else u
        history[:, k] = theta
        rr[k] = r
        for _ in range(substeps):
            theta, omega = _rk4_step_batch(rigs, theta, omega, tau, h, np.sin)
    return BatchResult(np.arange(n) * dt, history, rr)
