"""Anti-windup: when the torque the rod got falls short of the command, and which way.

A controller driving the plant hears ``applied_torque``, what the rod really got for each
of its samples. When that falls short of the command by more than a tolerance for
``WINDUP_SAMPLES`` samples in a row (the motor saturated, its watchdog held it off, or the
loop stalled and the plant stepped unpowered), the next sample is computed ``limited`` in
that direction: the controller does not integrate an error its actuator cannot act on
(conditional integration: ``hinf.DiscreteController.step``, ``switched.SwitchedController``).
The controller node (``nodes/controller_node.py``) feeds it; it is here without ROS
(``tests/test_windup.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from .sampling import NEVER, ON_ITS_WAY, Awaited, newest_at_or_before

#: anti-windup acts once the applied torque has fallen short this many samples in a row
WINDUP_SAMPLES = 3


class ShortfallDetector:
    """A shortfall of the applied torque that persists, and its direction.

    One answer short is not enough: the motor's fail-safe zeros share their stamps with
    the commands around a restart. A shortfall (saturation, a stall) counts once it has
    lasted ``samples`` samples in the same direction.

    Parameters
    ----------
    tolerance : float
        Shortfall [N m] above which a sample counts (above the motors' dead band near 0 V).
    samples : int
        Samples in a row it takes.
    """

    def __init__(self, tolerance: float, samples: int = WINDUP_SAMPLES) -> None:
        self.tolerance = tolerance
        self.samples = samples
        self.direction = 0  # of the current run: +1 the rod got less, -1 more
        self.run = 0  # samples in a row short in that direction

    def update(self, commanded: float, applied: float) -> int:
        """Take one sample's command and what the rod got for it.

        Parameters
        ----------
        commanded : float
            Our command for the sample [N m].
        applied : float
            The torque the rod got for it [N m].

        Returns
        -------
        int
            +1 or -1 (the rod got less or more than commanded) once the shortfall has
            lasted ``samples`` samples in that direction: the next sample is computed
            limited that way; 0 otherwise.
        """
        shortfall = commanded - applied
        if abs(shortfall) <= self.tolerance:
            direction = 0
        else:
            direction = 1 if shortfall > 0 else -1
        if direction and direction == self.direction:
            self.run += 1
        else:
            self.run = 1 if direction else 0
        self.direction = direction
        return direction if self.run >= self.samples else 0

    def reset(self) -> None:
        """Start over (a new timeline)."""
        self.direction = self.run = 0


def applied_lockstep(
    applied: Mapping[int, float],
    last_ns: int,
    newest_encoder_ns: int,
    pending: int,
    *,
    motor_in_graph: bool,
    motor_answered: bool,
) -> Awaited:
    """Lockstep: the torque the rod got for our last sample.

    Parameters
    ----------
    applied : Mapping[int, float]
        The applied torques by stamp.
    last_ns : int
        Our last sample's stamp [ns].
    newest_encoder_ns : int
        The newest encoder sample's stamp [ns].
    pending : int
        Encoder samples waiting to be answered (this one included).
    motor_in_graph : bool
        Whether ``applied_torque`` has a publisher.
    motor_answered : bool
        Whether an applied torque was ever admitted.

    Returns
    -------
    Awaited
        In, with the torque; in with 0.0 if the rod got none (a later sample of the plant
        came without our command: it stepped unpowered; or the motor is gone);
        ``NEVER`` if no motor ever answered; ``ON_ITS_WAY`` otherwise.
    """
    value = applied.get(last_ns)
    if value is not None:
        return Awaited.came(value)
    if not motor_in_graph:
        return Awaited.came(0.0) if motor_answered else NEVER
    if pending > 1 or any(last_ns < s <= newest_encoder_ns for s in applied):
        return Awaited.came(0.0)
    return ON_ITS_WAY


@dataclass(frozen=True)
class AppliedNow:
    """Realtime: what the rod got at or before our last sample.

    Attributes
    ----------
    sample : tuple of (int, float) or None
        ``(stamp, torque)``, or None if none came since our first sample.
    unpowered : bool
        No applied torque for the stall time: ``sample`` is then (our last sample, 0.0).
    none_came : bool
        No applied torque at all at or before our last sample.
    """

    sample: tuple[int, float] | None
    unpowered: bool
    none_came: bool


def applied_realtime(
    applied: dict[int, float], last_ns: int, first_ns: int | None, stall_ns: int
) -> AppliedNow:
    """Realtime: the newest applied torque at or before our last sample.

    Once none came for ``stall_ns`` the plant takes the rod as unpowered, and a motor
    not yet discovered delivers nothing either: the rod then got (our last sample, 0.0).

    Parameters
    ----------
    applied : dict[int, float]
        The applied torques by stamp, filled in stamp order.
    last_ns : int
        Our last sample's stamp [ns].
    first_ns : int or None
        Our first sample's stamp of this timeline [ns].
    stall_ns : int
        Sim time without an applied torque after which the rod is unpowered [ns].

    Returns
    -------
    AppliedNow
    """
    newest = newest_at_or_before(applied, last_ns)
    since = first_ns if newest is None else newest[0]
    unpowered = since is not None and last_ns - since > stall_ns
    return AppliedNow((last_ns, 0.0) if unpowered else newest, unpowered, newest is None)
