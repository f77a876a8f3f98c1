"""The closed loop offline, one case (ROS-free).

A plant, a controller sampled every dt with its torque held over the sample (zero-order
hold, as the plant node holds the last command), and an actuator between them.

Every offline path runs this loop: the switched runs of Yamanaka 2024 on the nonlinear
model (:func:`simulate`), the sweep's one-case reference, and the sampled linear π step
of Breganon 2021 (``hinf.linear_step``, on a :class:`LinearPlant`). Many cases at once:
:mod:`aeropend_control.simulation.batch`, held to this loop.

A controller is anything with ``step(theta, omega, r) -> (u, sigma)`` and a ``dt``:
``switched.SwitchedController`` and ``hinf.FeedbackLinearizedHinf`` (σ = 0, it has one
gain). A plant has ``theta``, ``omega`` and ``advance(tau, dt)``:
``aeropend_plant.model.Pendulum`` (RK4 on eq. 1) or :class:`LinearPlant`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from aeropend_msgs_util.checks import finite as _finite
from aeropend_msgs_util.checks import positive as _positive

__all__ = ['SimulationResult', 'LinearPlant', 'run', 'simulate', 'actuator_for']


@dataclass
class SimulationResult:
    """Samples k = 0 … n−1 at t_k = k dt of a run.

    Measured θ_k (as the controller saw it, before the sample's torque acts), true θ'_k,
    commanded and applied torque, σ (1-based), r.
    """

    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    u: np.ndarray  # torque applied to the rod (after the actuator clamp)
    u_cmd: np.ndarray  # torque the controller asked for
    sigma: np.ndarray
    r: np.ndarray
    #: the propellers' torque on the rod at t_k (a plant with ``thrust``: ``Pendulum``; with
    #: the rig's ``motor_lag`` it lags ``u``, without it is ``u`` of the sample before)
    thrust: np.ndarray | None = None


class LinearPlant:
    """A sampled linear plant x_{k+1} = A x_k + B u_k, θ_k = C x_k, starting at x = 0.

    The zero-order-hold sampling of a continuous one at its own dt. ``omega`` is not an
    output of it: NaN.
    """

    omega = math.nan

    def __init__(self, A, B, C, dt: float) -> None:
        self._a = np.array(A, dtype=np.float64, ndmin=2)
        self._b = np.array(B, dtype=np.float64, ndmin=2)[:, 0]
        self._c = np.array(C, dtype=np.float64, ndmin=2)[0, :]
        self.dt = _positive('dt', dt)
        self._x = np.zeros(self._a.shape[0])

    @property
    def theta(self) -> float:
        """θ_k = C x_k."""
        return cast(float, self._c @ self._x)  # (a numpy float64: a float)

    def advance(self, tau: float, dt: float) -> None:
        """Advance one sample under ``tau``; ``dt`` must be the plant's own (ValueError)."""
        if abs(dt - self.dt) > 1e-12 * dt:
            raise ValueError(f'a sampled plant advances by its own dt {self.dt}, not {dt}')
        self._x = self._a @ self._x + self._b * tau


def actuator_for(rig, actuator: str = 'motor') -> Callable[[float], float]:
    """Return the function from a torque command to the torque the rod gets.

    ``'motor'`` applies the motor node's default allocation (``passthrough``, clamped to
    [0, τ_max], for the counterweight rig; ``differential`` through the voltage fits for
    the two-propeller rig), ``'ideal'`` the command unchanged.
    """
    if actuator == 'ideal':
        return lambda u: u
    if actuator != 'motor':
        raise ValueError(f"actuator must be 'motor' or 'ideal', got {actuator!r}")
    from aeropend_plant.motor import MotorAllocator

    if rig.has_voltage_model:
        alloc = MotorAllocator('differential', left_fit=rig.left_fit, right_fit=rig.right_fit)
    else:
        alloc = MotorAllocator('passthrough', tau_max=rig.tau_max)
    return lambda u: alloc.allocate(u).tau_applied


def run(
    plant,
    controller,
    reference_fn: Callable[[float], float],
    n: int,
    dt: float,
    *,
    apply: Callable[[float], float] = lambda u: u,
    encoder=None,
    measure_velocity: bool = False,
) -> SimulationResult:
    """Run ``n`` samples of the loop.

    At t_k = k dt the controller gets θ_k (through ``encoder.measure`` if given; θ'_k only
    if ``measure_velocity``) and r(t_k); its command goes through ``apply`` to the plant,
    which advances by dt under it.
    """
    t = np.arange(n) * dt
    th, om, ua, uc, rr = (np.empty(n) for _ in range(5))
    sg = np.empty(n, dtype=int)
    thrust = np.empty(n) if hasattr(plant, 'thrust') else None
    for k in range(n):
        if thrust is not None:
            thrust[k] = plant.thrust
        tk = k * dt
        meas = encoder.measure(plant.theta) if encoder is not None else plant.theta
        r = reference_fn(tk)
        u, s = controller.step(meas, plant.omega if measure_velocity else None, r)
        tau = apply(u)
        th[k], om[k], ua[k], uc[k], sg[k], rr[k] = meas, plant.omega, tau, u, s, r
        plant.advance(tau, dt)
    return SimulationResult(t, th, om, ua, uc, sg, rr, thrust)


def simulate(
    rig,
    controller,
    reference_fn: Callable[[float], float],
    t_final: float,
    dt: float | None = None,
    theta_init: float = 0.0,
    *,
    omega_init: float = 0.0,
    encoder=None,
    measure_velocity: bool = False,
    substeps: int = 10,
    actuator: str = 'motor',
) -> SimulationResult:
    """Run the closed loop on the nonlinear model for ``t_final`` s.

    The model is eq. 1 of Yamanaka 2024 and eq. 2.1 of Breganon 2021
    (``aeropend_plant.model.Pendulum``, RK4 in ``substeps``), the thrust lagging the
    actuator's torque if the rig has a ``motor_lag``: the plant node's own pendulum.

    Parameters
    ----------
    rig : aeropend_plant.rig.Rig
        The plant's parameters.
    controller
        ``step(theta, omega, r) -> (u, sigma)`` and ``dt``: a ``SwitchedController`` or a
        ``FeedbackLinearizedHinf``.
    reference_fn : callable
        r(t), rad.
    t_final : float
        The run's length, s.
    dt : float, optional
        The sample time; the controller's (and it must equal it) if None.
    theta_init, omega_init : float
        The initial state (rad, rad/s).
    encoder : aeropend_plant.model.Encoder, optional
        What the controller measures θ through.
    measure_velocity : bool
        Give the controller θ' (else None: it estimates it).
    substeps : int
        RK4 steps per sample.
    actuator : {'motor', 'ideal'}
        As in :func:`actuator_for`.

    Returns
    -------
    SimulationResult
    """
    from aeropend_plant.model import Pendulum

    dt = controller.dt if dt is None else _positive('dt', dt)
    if abs(dt - controller.dt) > 1e-12 * dt:
        raise ValueError(f'dt {dt} differs from the controller dt {controller.dt}')
    t_final = _positive('t_final', t_final)
    apply = actuator_for(rig, actuator)
    plant = Pendulum(
        rig,
        theta=_finite('theta_init', theta_init),
        omega=_finite('omega_init', omega_init),
        substeps=substeps,
    )
    return run(
        plant,
        controller,
        reference_fn,
        int(round(t_final / dt)),
        dt,
        apply=apply,
        encoder=encoder,
        measure_velocity=measure_velocity,
    )
