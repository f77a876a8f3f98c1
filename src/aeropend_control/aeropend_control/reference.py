"""Reference profiles (ROS-free).

Steps, staircases, piecewise-constant profiles with optional ramps, and eq. 17 of Yamanaka
2024. Breganon 2021 Sec. 4: a π step at t = 1 s, and the staircase π/6 … π at t = 10 … 60 s.
Yamanaka 2024 eq. 17: :func:`reference_eq17`.
A profile is ``initial`` before ``times[0]``, then ``values[i]`` from ``times[i]`` on.
With ``ramp_time`` > 0 each change is a linear ramp of that length instead of a jump
(one documented way to start the switched controller without the first-step transient).
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass


class ReferenceError(ValueError):
    """A reference profile that cannot be followed: NaN, out of range, or malformed."""


@dataclass(frozen=True)
class PiecewiseProfile:
    """A piecewise-constant reference, optionally with ramps; built by :func:`make_profile`.

    Parameters
    ----------
    times : tuple of float
        The instants (s, increasing) at which the reference changes.
    values : tuple of float
        The value (rad) from each instant on; as many as ``times``.
    initial : float
        The value before ``times[0]``.
    ramp_time : float
        0: each change is a jump; > 0: a linear ramp of this length (s).
    """

    times: tuple[float, ...]
    values: tuple[float, ...]
    initial: float = 0.0
    ramp_time: float = 0.0

    def describe(self) -> str:
        """Say the profile in words: ``r = 0 rad, then 3.14159 rad from t = 1 s``."""
        steps = ', '.join(
            f'{v:g} rad from t = {t:g} s' for t, v in zip(self.times, self.values, strict=True)
        )
        ramp = f' (ramps of {self.ramp_time:g} s)' if self.ramp_time > 0.0 else ''
        return f'r = {self.initial:g} rad' + (f', then {steps}{ramp}' if steps else '')

    def value(self, t: float) -> float:
        """Return the reference (rad) at time ``t`` (s)."""
        i = bisect.bisect_right(self.times, t)
        if i == 0:
            return self.initial
        target = self.values[i - 1]
        if self.ramp_time > 0.0:
            start = self.values[i - 2] if i >= 2 else self.initial
            frac = (t - self.times[i - 1]) / self.ramp_time
            if frac < 1.0:
                return start + frac * (target - start)
        return target


def make_profile(
    times: Sequence[float],
    values: Sequence[float],
    initial: float = 0.0,
    *,
    ramp_time: float = 0.0,
    min_value: float = -math.pi,
    max_value: float = math.pi,
) -> PiecewiseProfile:
    """Validate and build a profile.

    Parameters
    ----------
    times, values, initial, ramp_time
        As in :class:`PiecewiseProfile`: finite numbers, ``times`` >= 0 and strictly
        increasing, each step at least ``ramp_time`` long.
    min_value, max_value : float
        The range every value (``initial`` too) must lie in, rad.

    Returns
    -------
    PiecewiseProfile

    Raises
    ------
    ReferenceError
        For any value that breaks the above, naming it.

    Examples
    --------
    >>> from aeropend_control.reference import make_profile
    >>> profile = make_profile([1.0, 5.0], [0.5, 0.2], ramp_time=0.5)
    >>> print(profile.describe())
    r = 0 rad, then 0.5 rad from t = 1 s, 0.2 rad from t = 5 s (ramps of 0.5 s)
    >>> [profile.value(t) for t in (0.5, 1.25, 3.0, 6.0)]
    [0.0, 0.25, 0.5, 0.2]
    """
    times, values = list(times), list(values)
    if len(times) != len(values):
        raise ReferenceError(
            f'times ({len(times)}) and values ({len(values)}) must have the same length'
        )
    for name, seq in (('times', times), ('values', values)):
        for i, v in enumerate(seq):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ReferenceError(f'{name}[{i}] must be a finite number, got {v!r}')
    for name, v in (
        ('initial', initial),
        ('ramp_time', ramp_time),
        ('min_value', min_value),
        ('max_value', max_value),
    ):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ReferenceError(f'{name} must be a finite number, got {v!r}')
    if not min_value < max_value:
        raise ReferenceError(f'min_value {min_value} must be < max_value {max_value}')
    if ramp_time < 0.0:
        raise ReferenceError(f'ramp_time must be >= 0, got {ramp_time}')
    if any(t < 0.0 for t in times):
        raise ReferenceError(f'times must be >= 0, got {times}')
    if any(b <= a for a, b in itertools.pairwise(times)):
        raise ReferenceError(f'times must be strictly increasing, got {times}')
    if ramp_time > 0.0 and any(b - a < ramp_time for a, b in itertools.pairwise(times)):
        raise ReferenceError(f'ramp_time {ramp_time} is longer than a step of {times}')
    for name, v in [('initial', initial)] + [(f'values[{i}]', v) for i, v in enumerate(values)]:
        if not min_value <= v <= max_value:
            raise ReferenceError(f'{name} = {v} is outside [{min_value}, {max_value}]')
    return PiecewiseProfile(
        tuple(float(t) for t in times),
        tuple(float(v) for v in values),
        float(initial),
        float(ramp_time),
    )


#: Eq. 17 as a profile (times, values, initial): what the sweep follows. A profile takes a
#: new value at its instant; :func:`reference_eq17` keeps the printed closed intervals, so
#: at t = 10, 30 and 40 s exactly the two differ by one sample.
EQ17 = ([10.0, 20.0, 30.0, 40.0], [0.5235, 0.3490, 0.5235, 0.3490], 0.3490)


def reference_eq17(t: float) -> float:
    """Return the reference of eq. 17 (Yamanaka 2024) at ``t``, with its closed intervals.

    0.3490 rad on [0, 10], 0.5235 on (10, 20), 0.3490 on [20, 30], 0.5235 on (30, 40],
    0.3490 otherwise (t > 40).

    Examples
    --------
    >>> from aeropend_control.reference import reference_eq17
    >>> [reference_eq17(t) for t in (10.0, 15.0, 20.0, 45.0)]
    [0.349, 0.5235, 0.349, 0.349]
    """
    if 0.0 <= t <= 10.0:
        return 0.3490
    if 10.0 < t < 20.0:
        return 0.5235
    if 20.0 <= t <= 30.0:
        return 0.3490
    if 30.0 < t <= 40.0:
        return 0.5235
    return 0.3490
