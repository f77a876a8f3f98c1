"""The nonlinear pendulum model and its fixed-step integrator (ROS-free).

J θ'' = −k_g sin θ − b θ' + τ   (Breganon 2021 eq. 2.1, Yamanaka 2024 eq. 1)

Fixed-step RK4 with substeps, torque held constant over a sample (the motor's zero-order
hold): the same torque sequence always gives the same trajectory, bit for bit, which is
what lockstep runs rely on. An adaptive solver would not.

With a rig's ``motor_lag`` T > 0 the rod gets the propellers' thrust z, which follows the
motors' held torque τ through z' = (τ − z)/T (a propeller's spin-up, issue 21). Over a
sample τ is constant, so z(s) = τ + (z₀ − τ) e^(−s/T) exactly: RK4 on (θ, θ') takes it at
its stage times (:func:`rk4_step_lagged`), stable for any T (no stiff third state), and z
itself is exact. The lag lives here, with the rod, and not in the motor node: the motor
node's ``applied_torque`` stays what the motors were driven to after the clamp, which
anti-windup compares with the command (a lag seen there would read as a shortfall on every
transient and stop the integrators), and the plant node and the offline closed loop
(``aeropend_control.simulation``) both advance this same ``Pendulum``, so they agree.
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass

import numpy as np

from .rig import Rig


def acceleration(rig: Rig, theta: float, omega: float, tau: float, sin=math.sin) -> float:
    """Return θ'' of eq. 2.1 (Breganon 2021; eq. 1 of Yamanaka 2024).

    ``rig`` needs only ``k_g``, ``b`` and ``J``: with arrays of them and ``sin=np.sin``
    this is every case of a batch at once, the same operations in the same order, so each
    case is bit for bit the one-case result.
    """
    return (-rig.k_g * sin(theta) - rig.b * omega + tau) / rig.J


def rk4_step(
    rig: Rig, theta: float, omega: float, tau: float, dt: float, sin=math.sin
) -> tuple[float, float]:
    """Take one classical Runge–Kutta step of length dt with τ held constant.

    On arrays too, as :func:`acceleration`.

    Returns
    -------
    tuple of (float, float)
        θ and θ' after the step.
    """
    k1t, k1w = omega, acceleration(rig, theta, omega, tau, sin)
    k2t = omega + 0.5 * dt * k1w
    k2w = acceleration(rig, theta + 0.5 * dt * k1t, k2t, tau, sin)
    k3t = omega + 0.5 * dt * k2w
    k3w = acceleration(rig, theta + 0.5 * dt * k2t, k3t, tau, sin)
    k4t = omega + dt * k3w
    k4w = acceleration(rig, theta + dt * k3t, k4t, tau, sin)
    # (new values, not +=: on arrays that would change the caller's)
    return (
        theta + dt / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t),
        omega + dt / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w),
    )


def rk4_step_lagged(
    rig: Rig,
    theta: float,
    omega: float,
    thrust: float,
    tau: float,
    dt: float,
    decay_half: float,
    decay: float,
    disturbance: float = 0.0,
) -> tuple[float, float, float]:
    """Take one RK4 step of length dt with the thrust lagging the held torque τ.

    The thrust z(s) = τ + (z₀ − τ) e^(−s/T) is exact; ``decay_half`` = e^(−dt/2T) and
    ``decay`` = e^(−dt/T) (computed once per sample). ``disturbance`` acts on the rod
    without lag.

    Returns
    -------
    tuple of (float, float, float)
        θ, θ' and the thrust z after the step.
    """
    gap = thrust - tau
    z0 = thrust + disturbance
    z1 = tau + gap * decay_half + disturbance
    z2 = tau + gap * decay
    k1t, k1w = omega, acceleration(rig, theta, omega, z0)
    k2t = omega + 0.5 * dt * k1w
    k2w = acceleration(rig, theta + 0.5 * dt * k1t, k2t, z1)
    k3t = omega + 0.5 * dt * k2w
    k3w = acceleration(rig, theta + 0.5 * dt * k2t, k3t, z1)
    k4t = omega + dt * k3w
    k4w = acceleration(rig, theta + dt * k3t, k4t, z2 + disturbance)
    return (
        theta + dt / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t),
        omega + dt / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w),
        z2,
    )


@dataclass
class Pendulum:
    """State (θ, θ') of the rod, advanced one sample at a time.

    ``thrust``: the torque the propellers give the rod [N m]; with the rig's ``motor_lag``
    it is a state (starting at 0: the motors at rest), else the last torque advanced by.
    """

    rig: Rig
    theta: float = 0.0
    omega: float = 0.0
    substeps: int = 10
    thrust: float = 0.0

    def __post_init__(self) -> None:
        if not (
            math.isfinite(self.theta) and math.isfinite(self.omega) and math.isfinite(self.thrust)
        ):
            raise ValueError(
                f'initial state must be finite, got ({self.theta}, {self.omega}, {self.thrust})'
            )
        if (
            isinstance(self.substeps, bool)
            or not isinstance(self.substeps, int)
            or self.substeps < 1
        ):
            raise ValueError(f'substeps must be a positive integer, got {self.substeps!r}')

    def advance(
        self, tau: float, dt: float, disturbance: float | None = None
    ) -> tuple[float, float]:
        """Integrate over one sample of length dt under constant motor torque τ.

        ``disturbance`` [N m]: a torque on the rod besides the motors', constant over the
        sample and never lagged (None: none).
        """
        if not math.isfinite(tau):
            raise ValueError(f'torque must be finite, got {tau!r}')
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        h = dt / self.substeps
        theta, omega = self.theta, self.omega
        lag = self.rig.motor_lag
        if not lag:
            # (the papers' instant thrust: exactly the arithmetic it always was)
            total = tau if disturbance is None else tau + disturbance
            for _ in range(self.substeps):
                theta, omega = rk4_step(self.rig, theta, omega, total, h)
            self.thrust = tau
        else:
            decay_half, d = math.exp(-0.5 * h / lag), disturbance or 0.0
            decay, thrust = decay_half * decay_half, self.thrust
            for _ in range(self.substeps):
                theta, omega, thrust = rk4_step_lagged(
                    self.rig, theta, omega, thrust, tau, h, decay_half, decay, d
                )
            self.thrust = thrust
        self.theta, self.omega = theta, omega
        return theta, omega


@dataclass(frozen=True)
class TorqueDisturbance:
    """A torque on the rod besides the motors' [N m], piecewise constant.

    ``values[i]`` from ``times[i]`` on, none before ``times[0]``. A constant bias is ``times=(0,),
    values=(d,)``: what an unmodelled friction offset, a cable or a miscalibrated motor
    does to the rig (Breganon 2021 Sec. 5 asks for validation "with disturbances").
    """

    times: tuple[float, ...] = (0.0,)
    values: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        times = tuple(float(t) for t in self.times)
        values = tuple(float(v) for v in self.values)
        if len(times) != len(values) or not times:
            raise ValueError(
                f'disturbance needs as many times as values (at least one), got '
                f'{len(times)} and {len(values)}'
            )
        if not all(math.isfinite(x) for x in times + values):
            raise ValueError(f'disturbance times and values must be finite, got {times}, {values}')
        if any(t < 0.0 for t in times) or any(b <= a for a, b in itertools.pairwise(times)):
            raise ValueError(f'disturbance times must be >= 0 and increasing, got {times}')
        object.__setattr__(self, 'times', times)
        object.__setattr__(self, 'values', values)

    def __bool__(self) -> bool:
        return any(self.values)

    def at(self, t: float) -> float:
        """Return the disturbance torque at sim time ``t`` [s]."""
        i = bisect.bisect_right(self.times, t)
        return self.values[i - 1] if i else 0.0


class Encoder:
    """Quantized, optionally noisy angle measurement (seeded, so runs repeat)."""

    def __init__(self, counts_per_rev: int = 0, noise_std: float = 0.0, seed: int = 0):
        if (
            isinstance(counts_per_rev, bool)
            or not isinstance(counts_per_rev, int)
            or counts_per_rev < 0
        ):
            raise ValueError(f'counts_per_rev must be >= 0, got {counts_per_rev}')
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f'noise_std must be finite and >= 0, got {noise_std}')
        self.resolution = 2.0 * math.pi / counts_per_rev if counts_per_rev else 0.0
        self.noise_std = noise_std
        self._rng = np.random.default_rng(seed)

    def measure(self, theta: float) -> float:
        """Return the measured angle: θ plus the noise, rounded to the resolution."""
        if self.noise_std:
            theta += float(self._rng.normal(0.0, self.noise_std))
        if self.resolution:
            theta = round(theta / self.resolution) * self.resolution
        return theta
