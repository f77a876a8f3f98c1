"""Tests for aeropend_control.reference: steps, staircases, ramps and their validation.

Breganon 2021 Sec. 4: a π step at t = 1 s; the staircase π/6 … π at t = 10 … 60 s.
"""

import math

import pytest

from aeropend_control.reference import PiecewiseProfile, ReferenceError, make_profile

EPS = 1e-9
STAIR_T = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
STAIR_V = [math.pi / 6, math.pi / 3, math.pi / 2, 2 * math.pi / 3, 5 * math.pi / 6, math.pi]


def test_pi_step_at_one_second():
    p = make_profile([1.0], [math.pi])
    assert isinstance(p, PiecewiseProfile)
    assert p.value(0.0) == 0.0
    assert p.value(1.0 - EPS) == 0.0
    assert p.value(1.0) == math.pi  # the new value holds from times[i] on
    assert p.value(1.0 + EPS) == math.pi
    assert p.value(1e6) == math.pi


def test_step_with_initial_value():
    p = make_profile([2.0], [-0.5], initial=0.25)
    assert p.value(-1.0) == 0.25 and p.value(2.0 - EPS) == 0.25
    assert p.value(2.0) == -0.5


def test_staircase_breganon():
    p = make_profile(STAIR_T, STAIR_V)
    assert p.value(0.0) == 0.0 and p.value(10.0 - EPS) == 0.0
    for i, (t, v) in enumerate(zip(STAIR_T, STAIR_V, strict=True)):
        before = STAIR_V[i - 1] if i else 0.0
        assert p.value(t - EPS) == before
        assert p.value(t) == v
        assert p.value(t + 5.0) == v
    assert p.value(1000.0) == math.pi


def test_staircase_at_zero_time():
    p = make_profile([0.0, 5.0], [0.5, 1.0], initial=-0.5)
    assert p.value(-EPS) == -0.5
    assert p.value(0.0) == 0.5
    assert p.value(5.0) == 1.0


def test_empty_profile_is_constant_initial():
    p = make_profile([], [], initial=0.3)
    for t in (0.0, 10.0, 1e9):
        assert p.value(t) == 0.3


def test_ramp_single_step():
    p = make_profile([1.0], [math.pi], ramp_time=2.0)
    assert p.value(0.5) == 0.0
    assert p.value(1.0) == 0.0  # a ramp starts from the old value
    assert p.value(1.5) == pytest.approx(math.pi / 4, rel=1e-15)
    assert p.value(2.0) == pytest.approx(math.pi / 2, rel=1e-15)
    assert p.value(3.0 - EPS) == pytest.approx(math.pi, abs=1e-8)
    assert p.value(3.0) == math.pi
    assert p.value(10.0) == math.pi
    # Slope is (target − start) / ramp_time.
    assert (p.value(2.5) - p.value(1.5)) == pytest.approx(math.pi / 2, rel=1e-14)


def test_ramp_staircase_is_continuous():
    p = make_profile(STAIR_T, STAIR_V, ramp_time=4.0)
    for i, t in enumerate(STAIR_T):
        before = STAIR_V[i - 1] if i else 0.0
        assert p.value(t) == pytest.approx(before, abs=1e-15)
        assert p.value(t - EPS) == pytest.approx(before, abs=1e-15)
        mid = before + 0.5 * (STAIR_V[i] - before)
        assert p.value(t + 2.0) == pytest.approx(mid, rel=1e-14)
        assert p.value(t + 4.0) == STAIR_V[i]
        assert p.value(t + 7.0) == STAIR_V[i]
    # Step size on a fine grid never exceeds slope × dt: no jumps anywhere.
    dt = 1e-3
    slope = (math.pi / 6) / 4.0
    prev = p.value(0.0)
    for k in range(1, 70001):
        v = p.value(k * dt)
        assert abs(v - prev) <= slope * dt * (1 + 1e-9)
        prev = v


def test_ramp_equal_to_step_spacing_allowed():
    p = make_profile([1.0, 3.0], [1.0, 2.0], ramp_time=2.0)
    assert p.value(2.0) == pytest.approx(0.5)
    assert p.value(3.0) == 1.0  # first ramp just finished
    assert p.value(4.0) == pytest.approx(1.5)
    assert p.value(5.0) == 2.0


def test_ramp_downwards_and_from_initial():
    p = make_profile([0.0, 10.0], [1.0, -1.0], initial=0.5, ramp_time=1.0)
    assert p.value(0.25) == pytest.approx(0.625)
    assert p.value(10.5) == pytest.approx(0.0, abs=1e-15)
    assert p.value(11.0) == -1.0


def test_values_are_stored_as_floats():
    p = make_profile([1, 2], [0, 1], initial=0)
    assert p.times == (1.0, 2.0) and p.values == (0.0, 1.0)
    assert all(isinstance(x, float) for x in p.times + p.values + (p.initial, p.ramp_time))


def test_range_bounds_inclusive():
    make_profile([1.0, 2.0], [math.pi, -math.pi])
    make_profile([1.0], [5.0], min_value=0.0, max_value=5.0)


# --- validation ----------------------------------------------------------------------


@pytest.mark.parametrize(
    'times,values,part',
    [
        ([1.0, math.nan], [0.0, 1.0], 'times[1]'),
        ([1.0], [math.nan], 'values[0]'),
        ([1.0], [math.inf], 'values[0]'),
        ([math.inf], [1.0], 'times[0]'),
        ([1.0], ['1.0'], 'values[0]'),
        ([1.0], [True], 'values[0]'),
        ([None], [1.0], 'times[0]'),
    ],
)
def test_non_finite_or_non_number_entries(times, values, part):
    with pytest.raises(ReferenceError) as exc:
        make_profile(times, values)
    assert part in str(exc.value) and 'finite number' in str(exc.value)


@pytest.mark.parametrize('name', ['initial', 'ramp_time', 'min_value', 'max_value'])
def test_non_finite_scalars(name):
    kwargs = {name: math.nan}
    with pytest.raises(ReferenceError, match=name):
        if name == 'initial':
            make_profile([1.0], [1.0], math.nan)
        else:
            make_profile([1.0], [1.0], **kwargs)


def test_out_of_range_value():
    with pytest.raises(ReferenceError, match=r'values\[1\] = 3\.2 is outside'):
        make_profile([1.0, 2.0], [1.0, 3.2])
    with pytest.raises(ReferenceError, match=r'values\[0\]'):
        make_profile([1.0], [-math.pi - 1e-12])
    with pytest.raises(ReferenceError, match='initial'):
        make_profile([1.0], [1.0], initial=4.0)
    with pytest.raises(ReferenceError, match='outside'):
        make_profile([1.0], [0.5], min_value=0.0, max_value=0.4)


def test_bad_bounds():
    with pytest.raises(ReferenceError, match='min_value'):
        make_profile([1.0], [0.0], min_value=1.0, max_value=1.0)
    with pytest.raises(ReferenceError, match='min_value'):
        make_profile([1.0], [0.0], min_value=2.0, max_value=-2.0)


def test_mismatched_lengths():
    with pytest.raises(ReferenceError, match=r'times \(2\) and values \(1\)'):
        make_profile([1.0, 2.0], [1.0])
    with pytest.raises(ReferenceError, match='same length'):
        make_profile([], [1.0])


@pytest.mark.parametrize('times', [[2.0, 1.0], [1.0, 1.0], [1.0, 3.0, 2.0]])
def test_non_increasing_times(times):
    with pytest.raises(ReferenceError, match='strictly increasing'):
        make_profile(times, [0.1] * len(times))


def test_negative_times():
    with pytest.raises(ReferenceError, match='>= 0'):
        make_profile([-1.0, 1.0], [0.1, 0.2])
    with pytest.raises(ReferenceError, match='>= 0'):
        make_profile([-1e-12], [0.1])


def test_negative_ramp():
    with pytest.raises(ReferenceError, match='ramp_time must be >= 0'):
        make_profile([1.0], [1.0], ramp_time=-0.1)


def test_ramp_longer_than_step():
    with pytest.raises(ReferenceError, match='longer than a step'):
        make_profile([1.0, 2.0], [1.0, 2.0], ramp_time=1.5)
    with pytest.raises(ReferenceError, match='longer than a step'):
        make_profile(STAIR_T, STAIR_V, ramp_time=10.0 + 1e-9)
    # Only gaps between changes limit the ramp; the last ramp may be any length.
    p = make_profile([1.0], [1.0], ramp_time=100.0)
    assert p.value(51.0) == pytest.approx(0.5)


def test_reference_error_is_value_error():
    assert issubclass(ReferenceError, ValueError)


def test_describing_a_profile_with_more_times_than_values_raises():
    """A profile built by hand (not by make_profile) with a time and no value: describe()
    says so (zip strict) instead of leaving the time out of its sentence."""
    ok = PiecewiseProfile((1.0,), (math.pi,))
    assert ok.describe() == 'r = 0 rad, then 3.14159 rad from t = 1 s'
    with pytest.raises(ValueError, match='zip'):
        PiecewiseProfile((1.0, 2.0), (math.pi,)).describe()
