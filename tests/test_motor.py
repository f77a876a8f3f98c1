"""Tests for aeropend_plant.motor: cubic fits of Breganon 2021 eq. 2.16 and allocation."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from aeropend_plant.motor import CubicFit, MotorAllocator, MotorOutput

# eq. 2.16, typed in from the paper.
LEFT = (24.1725, -16.6195, 10.7176, 0.0839)
RIGHT = (33.1576, -28.5849, 13.5630, -0.05)


def poly(c, tau):
    return c[0] * tau**3 + c[1] * tau**2 + c[2] * tau + c[3]


def inverse(c, volts):
    """τ with V(τ) = volts by bracketing (independent of np.roots)."""
    return brentq(lambda t: poly(c, t) - volts, -10.0, 10.0, xtol=1e-15, rtol=1e-15)


def differential(**kw):
    return MotorAllocator('differential', left_fit=LEFT, right_fit=RIGHT, **kw)


def shared(**kw):
    return MotorAllocator('shared', left_fit=LEFT, right_fit=RIGHT, **kw)


def test_shipped_rig_fits_are_eq_2_16():
    from aeropend_plant.rig import load_rig

    rig = load_rig('breganon2021')
    assert rig.left_fit == LEFT and rig.right_fit == RIGHT


# --- CubicFit ------------------------------------------------------------------------


@pytest.mark.parametrize('coeffs', [LEFT, RIGHT], ids=['left', 'right'])
def test_fit_voltage_is_the_polynomial(coeffs):
    fit = CubicFit(coeffs)
    for tau in (-0.5, 0.0, 0.1, 0.5, 0.95, 1.2):
        assert fit.voltage(tau) == pytest.approx(poly(coeffs, tau), rel=1e-14, abs=1e-15)
    assert fit.voltage(0.0) == coeffs[3]


@pytest.mark.parametrize('coeffs', [LEFT, RIGHT], ids=['left', 'right'])
def test_fit_inverse_round_trip(coeffs):
    # τ(V(τ)) = τ and V(τ(V)) = V to 1e-12 over the operating range and beyond
    # (the Newton polish in torque() brings the root to machine precision).
    fit = CubicFit(coeffs)
    for tau in np.linspace(-1.0, 1.5, 1001):
        assert abs(fit.torque(fit.voltage(float(tau))) - tau) < 1e-12
    for volts in np.linspace(-24.0, 24.0, 1001):
        assert abs(fit.voltage(fit.torque(float(volts))) - volts) < 1e-12


@pytest.mark.parametrize('coeffs', [LEFT, RIGHT], ids=['left', 'right'])
def test_fit_inverse_matches_bracketing_root(coeffs):
    fit = CubicFit(coeffs)
    for volts in (0.0, 1.0, 5.0, 12.0, 16.2, 24.0):
        assert fit.torque(volts) == pytest.approx(inverse(coeffs, volts), abs=1e-12)


def test_fit_zero_torque_voltages():
    # The right fit is negative at τ = 0: it reaches 0 V at τ ≈ 0.0037 N m (the module's
    # documented dead band); the left fit reaches 0 V below zero torque.
    assert CubicFit(RIGHT).torque(0.0) == pytest.approx(0.0037155, abs=1e-6)
    assert CubicFit(LEFT).torque(0.0) < 0.0


@pytest.mark.parametrize(
    'coeffs',
    [(1.0, 3.0, 1.0, 0.0), (-1.0, 0.0, 1.0, 0.0), (1.0, 0.0, 0.0, 0.0), (1.0, 3.0, 3.0, 0.0)],
)
def test_fit_rejects_non_monotone(coeffs):
    with pytest.raises(ValueError, match='increasing'):
        CubicFit(coeffs)


# --- differential mode ---------------------------------------------------------------


def test_differential_direction_and_exact_torque():
    m = differential()
    for tau in np.linspace(0.01, 0.95, 40):
        out = m.allocate(float(tau))
        assert out.v_right == 0.0 and out.v_left == pytest.approx(poly(LEFT, tau), rel=1e-14)
        assert not out.saturated
        assert out.tau_applied == pytest.approx(tau, abs=1e-12)
    for tau in np.linspace(-0.95, -0.01, 40):
        out = m.allocate(float(tau))
        assert out.v_left == 0.0 and out.v_right == pytest.approx(poly(RIGHT, -tau), rel=1e-14)
        assert not out.saturated
        assert out.tau_applied == pytest.approx(tau, abs=1e-12)


def test_differential_zero_command_uses_left_only():
    out = differential().allocate(0.0)
    assert out.v_left == LEFT[3] and out.v_right == 0.0  # 0.0839 V: the fit's τ = 0
    assert out.tau_applied == pytest.approx(0.0, abs=1e-12)
    assert not out.saturated


def test_differential_right_dead_band_reported():
    # |τ| < 0.0037 on the right: V < 0 clamps to 0 V (off), no thrust, flagged.
    out = differential().allocate(-0.002)
    assert out.v_right == 0.0 and out.tau_applied == 0.0 and out.saturated
    out = differential().allocate(-0.004)
    assert out.v_right > 0.0 and not out.saturated
    assert out.tau_applied == pytest.approx(-0.004, abs=1e-12)


def test_paper_peak_torque_voltage():
    # The π step's torque peaks near 0.95 N m (measured on this plant); the paper's voltage
    # plot shows ~16.2 V on the left motor. The fit at 0.95 N m gives 15.99 V.
    m = differential()
    out = m.allocate(0.95)
    assert 15.0 < out.v_left < 17.5
    assert out.v_left == pytest.approx(15.9914184375, abs=1e-9)  # by hand from eq. 2.16
    assert not out.saturated  # default 24 V supply leaves it unsaturated
    # The torque that needs exactly 16.2 V is only slightly above 0.95 N m.
    assert inverse(LEFT, 16.2) == pytest.approx(0.9547, abs=1e-4)


def test_12V_clamp_limits_torque_left():
    m = differential(v_max=12.0)
    limit = inverse(LEFT, 12.0)  # 0.8491 N m
    assert limit == pytest.approx(0.849104, abs=1e-6)
    for tau in (0.86, 0.95, 2.0, 100.0):
        out = m.allocate(tau)
        assert out.v_left == 12.0 and out.v_right == 0.0
        assert out.saturated
        assert out.tau_applied == pytest.approx(limit, abs=1e-12)
    below = m.allocate(0.84)
    assert not below.saturated and below.tau_applied == pytest.approx(0.84, abs=1e-12)


def test_12V_clamp_limits_torque_right():
    m = differential(v_max=12.0)
    limit = inverse(RIGHT, 12.0)
    out = m.allocate(-1.0)
    assert out.v_right == 12.0 and out.saturated
    assert out.tau_applied == pytest.approx(-limit, abs=1e-12)


def test_differential_v_min_above_zero_torque_voltage():
    # A supply that cannot go below 1 V: a small command gets the torque of 1 V.
    m = differential(v_min=1.0)
    out = m.allocate(0.01)
    assert out.v_left == 1.0 and out.saturated
    assert out.tau_applied == pytest.approx(inverse(LEFT, 1.0), abs=1e-12)


# --- shared mode ---------------------------------------------------------------------


def test_shared_splits_half_each():
    m = shared()
    for tau in (0.05, 0.2, 0.8):
        out = m.allocate(tau)
        assert out.v_left == pytest.approx(poly(LEFT, tau / 2), rel=1e-14)
        assert out.v_right == pytest.approx(poly(RIGHT, tau / 2), rel=1e-14)
        assert not out.saturated
        assert out.tau_applied == pytest.approx(tau, abs=1e-12)


def test_shared_needs_negative_supply_to_reverse():
    out = shared().allocate(-0.2)  # v_min = 0: both clamp to 0 V (off)
    assert out.v_left == 0.0 and out.v_right == 0.0
    assert out.tau_applied == 0.0 and out.saturated
    m = shared(v_min=-24.0)
    for tau in (-0.8, -0.2, -0.01, 0.0, 0.3):
        out = m.allocate(tau)
        assert out.v_left == pytest.approx(poly(LEFT, tau / 2), rel=1e-14, abs=1e-15)
        assert out.v_right == pytest.approx(poly(RIGHT, tau / 2), rel=1e-14, abs=1e-15)
        assert not out.saturated
        assert out.tau_applied == pytest.approx(tau, abs=1e-12)
    assert m.allocate(-0.2).v_left < 0.0 and m.allocate(-0.2).v_right < 0.0


def test_shared_saturates_symmetrically():
    m = shared(v_min=-12.0, v_max=12.0)
    out = m.allocate(5.0)
    assert out.v_left == 12.0 and out.v_right == 12.0 and out.saturated
    assert out.tau_applied == pytest.approx(inverse(LEFT, 12.0) + inverse(RIGHT, 12.0), abs=1e-12)


# --- passthrough ---------------------------------------------------------------------


def test_passthrough_clamps_to_zero_and_tau_max():
    m = MotorAllocator('passthrough', tau_max=0.3)
    for tau, applied, sat in [
        (0.0, 0.0, False),
        (0.0716, 0.0716, False),
        (0.3, 0.3, False),
        (0.31, 0.3, True),
        (5.0, 0.3, True),
        (-0.1, 0.0, True),
    ]:
        out = m.allocate(tau)
        assert out.tau_applied == applied and out.saturated is sat
        assert math.isnan(out.v_left) and math.isnan(out.v_right)


def test_passthrough_needs_tau_max():
    for bad in (None, 0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='tau_max'):
            MotorAllocator('passthrough', tau_max=bad)


# --- off, bad inputs, constructor ---------------------------------------------------


@pytest.mark.parametrize(
    'mk',
    [differential, shared, lambda: MotorAllocator('passthrough', tau_max=0.3)],
    ids=['differential', 'shared', 'passthrough'],
)
def test_off_gives_zero_torque(mk):
    out = mk().off()
    assert isinstance(out, MotorOutput)
    assert out.tau_applied == 0.0 and not out.saturated


def test_off_voltages_zero_with_fits():
    out = differential().off()
    assert out.v_left == 0.0 and out.v_right == 0.0


@pytest.mark.parametrize(
    'mk',
    [differential, shared, lambda: MotorAllocator('passthrough', tau_max=0.3)],
    ids=['differential', 'shared', 'passthrough'],
)
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_command_raises(mk, bad):
    with pytest.raises(ValueError, match='finite'):
        mk().allocate(bad)


@pytest.mark.parametrize(
    'v_min,v_max', [(12.0, 12.0), (24.0, 0.0), (math.nan, 24.0), (0.0, math.inf)]
)
def test_bad_supply_rejected(v_min, v_max):
    with pytest.raises(ValueError, match='v_min < v_max'):
        differential(v_min=v_min, v_max=v_max)


@pytest.mark.parametrize('mode', ['differential', 'shared'])
def test_missing_fits_rejected(mode):
    with pytest.raises(ValueError, match='fits'):
        MotorAllocator(mode, left_fit=LEFT)
    with pytest.raises(ValueError, match='fits'):
        MotorAllocator(mode, right_fit=RIGHT)
    with pytest.raises(ValueError, match='passthrough'):
        MotorAllocator(mode)


def test_unknown_mode_rejected():
    with pytest.raises(ValueError, match='mode'):
        MotorAllocator('both', left_fit=LEFT, right_fit=RIGHT)


def test_non_monotone_fit_rejected_by_allocator():
    with pytest.raises(ValueError, match='increasing'):
        MotorAllocator('differential', left_fit=(1.0, 3.0, 1.0, 0.0), right_fit=RIGHT)


@pytest.mark.parametrize('tau', [-0.5, -0.004, -0.002, -1e-6, 0.0, 1e-6, 0.002, 0.3])
def test_idling_propellers_give_every_small_torque_exactly(tau):
    # Both propellers at >= 0.01 N m: out of the right motor's 0.0037 N m dead band, so a
    # command inside it (refused by the plain differential allocation above) is delivered.
    out = differential(idle_torque=0.01).allocate(tau)
    assert out.v_left > 0.0 and out.v_right > 0.0 and not out.saturated
    assert out.tau_applied == pytest.approx(tau, abs=1e-15)
    assert out.v_left == pytest.approx(poly(LEFT, 0.01 + max(tau, 0.0)), rel=1e-14)
    assert out.v_right == pytest.approx(poly(RIGHT, 0.01 + max(-tau, 0.0)), rel=1e-14)


def test_motor_gain_error_scales_what_the_rod_gets():
    plain, worn = differential(), differential(gains=(0.9, 1.1))
    for tau in (0.5, -0.5):
        a, b = plain.allocate(tau), worn.allocate(tau)
        assert (a.v_left, a.v_right) == (b.v_left, b.v_right)  # the motor does not know
        assert b.tau_applied == pytest.approx((0.9 if tau > 0 else 1.1) * tau, rel=1e-15)
    # gains of 1 change nothing, bit for bit (the README's scenarios stay as they were)
    for tau in np.linspace(-0.6, 0.9, 31):
        assert differential(gains=(1.0, 1.0)).allocate(tau) == plain.allocate(tau)
    for bad in ((0.0, 1.0), (1.0, math.nan), (1.0,)):
        with pytest.raises(ValueError, match='gains'):
            differential(gains=bad)
    with pytest.raises(ValueError, match='idle_torque'):
        differential(idle_torque=-0.01)
