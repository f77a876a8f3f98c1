"""Plausibility of joint-space samples (ROS-free): a value must be the pivot's, finite,
and within what the rig can physically do. A refused sample comes back as the reason, so
the node can count and say it, and its state is never touched by it."""

from __future__ import annotations

import math
from typing import Optional

from .cdr import PIVOT, CdrError, decode_clock, joint_value


def pivot_sample(
    data: bytes, field: str, limit: float
) -> tuple[int, Optional[float], Optional[str]]:
    """``(stamp_ns, value, None)`` of a serialized JointState: the ``field`` value of joint
    ``pivot``, finite and within +/-``limit`` (beyond it, e.g. 1e300, it is not a
    measurement or a command of this rig); or ``(stamp_ns, None, reason)``."""
    stamp, v, why = joint_value(data, PIVOT, field)
    if why is None:
        if not math.isfinite(v):
            why = f'{field} of {PIVOT!r} is {v}'
        elif abs(v) > limit:
            why = f'{field} of {PIVOT!r} is {v:.6g}, beyond the +/-{limit:.6g} limit'
    return stamp, (v if why is None else None), why


def clock_sample(data: bytes) -> tuple[int, None, Optional[str]]:
    """``(time_ns, None, None)`` of a serialized Clock, or a reason it is not one."""
    try:
        return decode_clock(data), None, None
    except CdrError as exc:
        return 0, None, f'not a Clock: {exc}'


class SpeedCheck:
    """Refuses an angle that moved faster than ``max_speed`` from the last accepted one:
    a single wrong sample (a wrong joint's value, a glitch) is a jump no rod makes. The
    bound grows with the time since the last accepted sample, so a real motion is never
    refused for long, and a new timeline starts it afresh (``reset``)."""

    def __init__(self, max_speed: float) -> None:
        self.max_speed = float(max_speed)
        self.last: Optional[tuple[int, float]] = None

    def reset(self) -> None:
        self.last = None

    def reason(self, stamp_ns: int, angle: float) -> Optional[str]:
        """Why ``angle`` at ``stamp_ns`` is refused, or None. (Judging changes nothing:
        the sample becomes the new reference only once the node takes it, ``accept``.)"""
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
        self.last = (stamp_ns, angle)
