"""Plausibility of joint-space samples (ROS-free).

A value must be the pivot's, finite, and within what the rig can physically do. A refused
sample comes back as the reason, so the node can count and say it, and its state is never
touched by it.
"""

from __future__ import annotations

import math

from .cdr import PIVOT, CdrError, decode_clock, joint_value

#: |encoder angle| beyond this is no count of the rod [rad]. The rod turns freely and its
#: incremental encoder counts turns without a bound of its own, so a rod that spun reads
#: many turns (aeropend_control.turns). 1e9 rad (at 100 rad/s, the fastest plausible rod,
#: 116 days of spinning) is where a double still resolves the angle to 1.2e-7 rad, finer
#: than any encoder (a 4096-count one resolves 1.5e-3 rad).
ENCODER_LIMIT = 1e9
#: |reference| beyond this (two turns either way) is no setpoint of the rod [rad]
REFERENCE_LIMIT = 4.0 * math.pi


def pivot_sample(data: bytes, field: str, limit: float) -> tuple[int, float | None, str | None]:
    """Read the pivot's ``field`` value from a serialized JointState, if it is plausible.

    Parameters
    ----------
    data : bytes
        A serialized ``sensor_msgs/msg/JointState`` (CDR).
    field : str
        ``'position'``, ``'velocity'`` or ``'effort'``.
    limit : float
        The largest magnitude this rig can have: beyond it (e.g. 1e300) a value is not a
        measurement or a command of the rig.

    Returns
    -------
    tuple of (int, float or None, str or None)
        ``(stamp_ns, value, None)``, or ``(stamp_ns, None, reason)`` for a sample that is
        not a JointState, has no finite pivot value, or is beyond ``limit``.
    """
    stamp, v, why = joint_value(data, PIVOT, field)
    if v is None:  # (joint_value gives a value or a reason, never both)
        return stamp, None, why
    if not math.isfinite(v):
        why = f'{field} of {PIVOT!r} is {v}'
    elif abs(v) > limit:
        why = f'{field} of {PIVOT!r} is {v:.6g}, beyond the +/-{limit:.6g} limit'
    return stamp, (v if why is None else None), why


def clock_sample(data: bytes) -> tuple[int, None, str | None]:
    """Read a serialized Clock: ``(time_ns, None, None)``, or ``(0, None, reason)``."""
    try:
        return decode_clock(data), None, None
    except CdrError as exc:
        return 0, None, f'not a Clock: {exc}'


class SpeedCheck:
    """Refuse an angle that moved faster than ``max_speed`` from the last accepted one.

    A single wrong sample (a wrong joint's value, a glitch) is a jump no rod makes. The
    bound grows with the time since the last accepted sample, so a real motion is never
    refused for long, and a new timeline starts it afresh (:meth:`reset`).

    Parameters
    ----------
    max_speed : float
        The fastest the rod can turn, rad/s.
    """

    def __init__(self, max_speed: float) -> None:
        self.max_speed = float(max_speed)
        self.last: tuple[int, float] | None = None

    def reset(self) -> None:
        """Forget the last accepted sample (a new timeline)."""
        self.last = None

    def reason(self, stamp_ns: int, angle: float) -> str | None:
        """Say why ``angle`` at ``stamp_ns`` is refused, or return None.

        Judging changes nothing: the sample becomes the new reference only once the node
        takes it (:meth:`accept`).
        """
        if self.last is not None and stamp_ns > self.last[0]:
            dt = (stamp_ns - self.last[0]) * 1e-9
            speed = abs(angle - self.last[1]) / dt
            if speed > self.max_speed:
                return (
                    f'angle jumped from {self.last[1]:.6g} to {angle:.6g} rad in '
                    f'{dt:.3g} s ({speed:.3g} rad/s, beyond {self.max_speed:g} rad/s)'
                )
        return None

    def accept(self, stamp_ns: int, angle: float) -> None:
        """Take ``angle`` at ``stamp_ns`` as the reference for the next judgement."""
        self.last = (stamp_ns, angle)
