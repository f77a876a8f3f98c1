"""Torque → motor voltage allocation with the cubic fits of Breganon 2021 eq. 2.16 (ROS-free).

The controller asks for a torque; the motors only take voltages, clamped to their supply.
So the torque the rod feels is the one the *clamped* voltages produce, read back through
the inverse fits: saturation acts inside the loop, as on the real rig.

Allocation modes (two-propeller rig):

- ``differential`` (default): one propeller per direction. τ ≥ 0 drives the left motor,
  τ < 0 the right one (its thrust acts the other way); the idle motor is off (0 V).
- ``shared``: both motors take τ/2 with reversible thrust (negative voltage, negative
  thrust), following the fits on both sides of zero; it needs v_min < 0 to reverse.

Default supply [0, 24] V: the paper gives no limits, and its π step needs about 16.2 V on
the left motor, so 24 V leaves it unsaturated. With v_min = 0 the right fit's negative
voltages for |τ| < 0.0037 N·m clamp to 0 V (off): a small dead band, reported as
saturation.

A motor at exactly 0 V is off and gives no thrust, whatever the fit extrapolates there
(the right fit gives 0.0037 N·m at 0 V). Below its zero-torque voltage a motor in
``differential`` mode gives no thrust either: a propeller does not pull backwards.

``idle_torque`` (``differential``, default 0): both motors give at least this torque and
the net torque is the command (τ_L − τ_R = τ), so neither propeller idles in its dead band
and the torque is continuous through zero. Integral action hunts across a dead band
(about 10 mrad at θ = π with the integral H∞ design); idling both propellers is how a
two-propeller rig avoids it, at the cost of some power.

``gains`` (left, right) scale what each motor really gives against its fit: a gain error
of the real motors (a worn propeller, a supply that sags), which the controllers do not
know of; (1, 1) is the fit itself.

``passthrough`` is for rigs without a voltage model (Yamanaka 2024: one propeller, no fit
in the paper): the torque is clamped to [0, τ_max] and no voltage is computed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MODES = ('differential', 'shared', 'passthrough')


class CubicFit:
    """V(τ) = c3 τ³ + c2 τ² + c1 τ + c0 (eq. 2.16) and its inverse τ(V).

    The rig loader guarantees V'(τ) > 0 everywhere, so τ(V) is the cubic's single real root.
    """

    def __init__(self, coefficients: tuple[float, float, float, float]):
        self.c = tuple(float(c) for c in coefficients)
        c3, c2, c1, _ = self.c
        if not (c3 > 0 and c1 > 0 and c2 * c2 < 3.0 * c3 * c1):
            raise ValueError(f'fit {coefficients} is not strictly increasing')

    def voltage(self, tau: float) -> float:
        """Return V(τ), the voltage the fit gives for torque ``tau``."""
        c3, c2, c1, c0 = self.c
        return ((c3 * tau + c2) * tau + c1) * tau + c0

    def torque(self, volts: float) -> float:
        """Return τ(V), the inverse of the fit, for ``volts``.

        The cubic's single real root in closed form (Cardano), then one Newton step to
        machine precision (V(τ(V)) == V to ~1e-15). A strictly increasing cubic has p > 0
        below, so there is one real root and no complex arithmetic: about 1 µs per motor
        sample at 1 kHz, where numpy's eigenvalue-based ``roots`` took 34 µs.

        Examples
        --------
        The left motor of Breganon's rig (eq. 2.16): the voltage for 0.05 N m, and back.

        >>> from aeropend_plant.motor import CubicFit
        >>> from aeropend_plant.rig import load_rig
        >>> fit = CubicFit(load_rig('breganon2021').left_fit)
        >>> volts = fit.voltage(0.05)
        >>> round(volts, 4), round(fit.torque(volts), 9)
        (0.5813, 0.05)
        """
        c3, c2, c1, c0 = self.c
        a, b, c = c2 / c3, c1 / c3, (c0 - volts) / c3
        p = b - a * a / 3.0
        q = (2.0 * a * a * a - 9.0 * a * b) / 27.0 + c
        # t^3 + p t + q = 0 with t = τ + a/3; u^3 = -q/2 - sign(q) sqrt(q^2/4 + p^3/27)
        # avoids the cancellation of the textbook form, and t = u - p / (3 u).
        u = math.cbrt(-0.5 * q - math.copysign(math.sqrt(0.25 * q * q + p * p * p / 27.0), q))
        tau = u - p / (3.0 * u) - a / 3.0
        return tau - (self.voltage(tau) - volts) / ((3 * c3 * tau + 2 * c2) * tau + c1)


@dataclass(frozen=True)
class MotorOutput:
    """What the motors do for one command: their voltages, the torque, whether clamped."""

    v_left: float  # NaN in passthrough mode: no voltage model
    v_right: float
    tau_applied: float
    saturated: bool


class MotorAllocator:
    """Map a torque command to clamped voltages and the torque they really produce.

    Parameters
    ----------
    mode : {'differential', 'shared', 'passthrough'}
        The allocation (see the module docstring).
    left_fit, right_fit : tuple of 4 float, optional
        The motors' cubic fits (c3, c2, c1, c0) of eq. 2.16; needed except in
        ``passthrough``.
    v_min, v_max : float
        The supply, V.
    tau_max : float, optional
        ``passthrough`` only: the command is clamped to [0, τ_max].
    gains : tuple of 2 float
        What each motor gives against its fit (1: the fit itself).
    idle_torque : float
        ``differential`` only: the torque both motors give at least, N m.

    Raises
    ------
    ValueError
        For an unknown mode, a missing or non-increasing fit, or a bad limit or gain.
    """

    def __init__(
        self,
        mode: str,
        *,
        left_fit=None,
        right_fit=None,
        v_min: float = 0.0,
        v_max: float = 24.0,
        tau_max: float | None = None,
        gains: tuple[float, float] = (1.0, 1.0),
        idle_torque: float = 0.0,
    ):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        self.mode = mode
        if mode == 'passthrough':
            if tau_max is None or not (math.isfinite(tau_max) and tau_max > 0):
                raise ValueError(f'passthrough needs tau_max > 0, got {tau_max!r}')
            self.tau_max = float(tau_max)
            return
        if left_fit is None or right_fit is None:
            raise ValueError(
                f"mode '{mode}' needs both motor fits; this rig has none (use 'passthrough')"
            )
        if not (math.isfinite(v_min) and math.isfinite(v_max) and v_min < v_max):
            raise ValueError(f'need finite v_min < v_max, got [{v_min}, {v_max}]')
        self.left, self.right = CubicFit(left_fit), CubicFit(right_fit)
        self.v_min, self.v_max = float(v_min), float(v_max)
        if len(gains) != 2 or not all(math.isfinite(g) and g > 0.0 for g in gains):
            raise ValueError(f'gains must be two finite numbers > 0, got {list(gains)}')
        self.gain_left, self.gain_right = (float(g) for g in gains)
        if not (math.isfinite(idle_torque) and idle_torque >= 0.0):
            raise ValueError(f'idle_torque must be finite and >= 0, got {idle_torque!r}')
        self.idle_torque = float(idle_torque)

    def _clamp(self, volts: float) -> tuple[float, bool]:
        clamped = min(max(volts, self.v_min), self.v_max)
        return clamped, clamped != volts

    @staticmethod
    def _thrust(
        fit: CubicFit, volts: float, clamped: bool, asked: float, reversible: bool
    ) -> float:
        """Return the torque a motor at ``volts`` gives.

        Unclamped, that is the ``asked`` torque the voltage was computed for (no need to
        invert the fit).
        """
        if volts == 0.0:
            return 0.0
        tau = fit.torque(volts) if clamped else asked
        return tau if reversible else max(tau, 0.0)

    def allocate(self, tau: float) -> MotorOutput:
        """Return the voltages for a torque command, and the torque they give once clamped."""
        if not math.isfinite(tau):
            raise ValueError(f'torque command must be finite, got {tau!r}')
        if self.mode == 'passthrough':
            applied = min(max(tau, 0.0), self.tau_max)
            return MotorOutput(math.nan, math.nan, applied, applied != tau)
        if self.mode == 'shared':
            half = 0.5 * tau
            v_l, sat_l = self._clamp(self.left.voltage(half))
            v_r, sat_r = self._clamp(self.right.voltage(half))
            applied = self.gain_left * self._thrust(
                self.left, v_l, sat_l, half, True
            ) + self.gain_right * self._thrust(self.right, v_r, sat_r, half, True)
            return MotorOutput(v_l, v_r, applied, sat_l or sat_r)
        if self.idle_torque:
            return self._idling(tau)
        if tau >= 0.0:
            v_l, sat = self._clamp(self.left.voltage(tau))
            return MotorOutput(
                v_l, 0.0, self.gain_left * self._thrust(self.left, v_l, sat, tau, False), sat
            )
        v_r, sat = self._clamp(self.right.voltage(-tau))
        return MotorOutput(
            0.0, v_r, -self.gain_right * self._thrust(self.right, v_r, sat, -tau, False), sat
        )

    def _idling(self, tau: float) -> MotorOutput:
        """``differential`` with both propellers at ``idle_torque`` or more: τ_L − τ_R = τ."""
        ask_l = self.idle_torque + max(tau, 0.0)
        ask_r = self.idle_torque + max(-tau, 0.0)
        v_l, sat_l = self._clamp(self.left.voltage(ask_l))
        v_r, sat_r = self._clamp(self.right.voltage(ask_r))
        applied = self.gain_left * self._thrust(
            self.left, v_l, sat_l, ask_l, False
        ) - self.gain_right * self._thrust(self.right, v_r, sat_r, ask_r, False)
        return MotorOutput(v_l, v_r, applied, sat_l or sat_r)

    def off(self) -> MotorOutput:
        """Return both motors off: the fail-safe state."""
        if self.mode == 'passthrough':
            return MotorOutput(math.nan, math.nan, 0.0, False)
        return MotorOutput(0.0, 0.0, 0.0, False)


#: a torque beyond this many times what the motors can give is not a command or a
#: measurement of this rig (1e300, a unit error): refused, where a merely large one is
#: saturated as the motors would
PLAUSIBLE_FACTOR = 10.0


def most_torque(rig, v_max: float = 24.0) -> float:
    """Return the most |torque| the rig's motors give at ``v_max``, in any allocation.

    Both propellers forward, as ``shared`` can; or the rig's ``tau_max`` for a rig without
    a voltage model. It is what a controller's output may ask for at all.
    """
    if rig.has_voltage_model:
        most = CubicFit(rig.left_fit).torque(v_max) + CubicFit(rig.right_fit).torque(v_max)
    else:
        most = rig.tau_max
    return abs(most)


def plausible_torque_limit(rig, v_max: float = 24.0) -> float:
    """Return the largest |torque| a node accepts on its inputs.

    ``PLAUSIBLE_FACTOR`` times :func:`most_torque`.
    """
    return PLAUSIBLE_FACTOR * most_torque(rig, v_max)
