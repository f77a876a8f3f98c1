"""Plausibility of joint-space samples (ROS-free): a value must be the named joint's, finite,
and within what the rig can physically do. A refused sample comes back as the reason, so
the node can count and say it, and its state is never touched by it."""

from __future__ import annotations

import math
from typing import Optional, Sequence


def joint_value(names: Sequence[str], values: Sequence[float], joint: str, field: str,
                limit: float) -> tuple[Optional[float], Optional[str]]:
    """The value of ``joint`` in a JointState-like sample, or ``(None, reason)``.

    ``values`` is the sample's ``field`` array, indexed like ``names``; ``limit`` bounds
    the magnitude (a value beyond it is not a measurement of this rig, e.g. 1e300)."""
    try:
        i = list(names).index(joint)
    except ValueError:
        return None, f'no joint {joint!r} (joints: {list(names)})'
    if i >= len(values):
        return None, f'no {field} for joint {joint!r}'
    v = float(values[i])
    if not math.isfinite(v):
        return None, f'{field} of {joint!r} is {v}'
    if abs(v) > limit:
        return None, f'{field} of {joint!r} is {v:.6g}, beyond the +/-{limit:.6g} limit'
    return v, None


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
        """Why ``angle`` at ``stamp_ns`` is refused, or None (then it is the new last)."""
        if self.last is not None and stamp_ns > self.last[0]:
            dt = (stamp_ns - self.last[0]) * 1e-9
            speed = abs(angle - self.last[1]) / dt
            if speed > self.max_speed:
                return (f'angle jumped from {self.last[1]:.6g} to {angle:.6g} rad in '
                        f'{dt:.3g} s ({speed:.3g} rad/s, beyond {self.max_speed:g} rad/s)')
        self.last = (stamp_ns, angle)
        return None
