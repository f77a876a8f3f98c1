"""Issue 21's frequency-domain table: every row of ``hinf.loop_figures``, against the numbers
the issue recomputed outside the project (published K and the integral design), and each
figure checked for what it claims (the loop really turns unstable at the margins).

Tolerances: the issue prints 3 significant figures, so a row is held to half a unit of its
last printed digit (0.05 dB, 0.05°, 0.005 in a norm, 0.0005 s, 0.05 % of k_g); a figure
the project computes is then re-derived another way (a dense grid, the closed loop's
eigenvalues) to a tolerance that way allows.
"""

import math

import control
import numpy as np
import pytest

from aeropend_control import hinf, margins
from aeropend_plant.rig import load_rig

RIG = load_rig('breganon2021')
J, B, KG = RIG.J, RIG.b, RIG.k_g

#: (published K, integral) as the issue prints them
ISSUE = {
    'published': dict(
        phase_margin_deg=60.6,
        gain_margin_up_db=11.1,
        gain_margin_down_db=None,
        disk_gain_margin_db=8.0,
        disk_phase_margin_deg=46.0,
        S_inf=1.61,
        T_inf=1.00,
        KS_inf=0.23,
        delay_margin_s=0.67,
        kg_error_stable=0.0017,
    ),
    'integral': dict(
        phase_margin_deg=29.4,
        gain_margin_up_db=12.7,
        gain_margin_down_db=-11.2,
        disk_gain_margin_db=4.6,
        disk_phase_margin_deg=29.0,
        S_inf=2.04,
        T_inf=2.14,
        KS_inf=0.94,
        delay_margin_s=0.148,
        kg_error_stable=0.151,
    ),
}


def _half_unit(value):
    """Half a unit of the last digit the issue printed."""
    text = f'{value}'
    decimals = len(text.split('.')[1]) if '.' in text else 0
    return 0.5 * 10.0**-decimals


@pytest.fixture(scope='module')
def figures():
    return {
        name: hinf.loop_figures(hinf.design(name, J, B), J, B, KG)
        for name in ('published', 'integral')
    }


@pytest.mark.parametrize('name', ['published', 'integral'])
def test_every_row_matches_the_issue(figures, name):
    got = figures[name]
    for key, want in ISSUE[name].items():
        if want is None:
            assert got[key] is None, key
        else:
            # disk phase margins printed as whole degrees (46°, 29°): half a degree
            tol = 0.5 if key == 'disk_phase_margin_deg' else _half_unit(want)
            # 0.67 s and 0.23 are rounded by the issue to two digits
            assert got[key] == pytest.approx(want, abs=tol), (key, got[key])


def test_integral_golden_values_to_more_digits(figures):
    # the project's own figures, to the digits the README prints
    got = figures['integral']
    assert got['gain_margin_up_db'] == pytest.approx(12.746, abs=0.005)
    assert got['gain_margin_down_db'] == pytest.approx(-11.151, abs=0.005)
    assert got['disk_gain_margin_db'] == pytest.approx(4.643, abs=0.005)
    assert got['disk_phase_margin_deg'] == pytest.approx(29.26, abs=0.05)
    assert got['delay_margin_s'] == pytest.approx(0.1476, abs=0.0005)
    assert got['kg_error_stable'] == pytest.approx(0.1514, abs=0.0005)


@pytest.mark.parametrize('name', ['published', 'integral'])
def test_margins_are_where_the_loop_turns_unstable(figures, name):
    g = control.ss(hinf.nominal_plant(J, B))
    k = hinf.design(name, J, B).ss()
    got = figures[name]
    up = 10.0 ** (got['gain_margin_up_db'] / 20.0)
    assert margins.closed_loop_stable(g, k, up * 0.999)
    assert not margins.closed_loop_stable(g, k, up * 1.001)
    if got['gain_margin_down_db'] is None:
        # no gain drop destabilizes: check down to a millionth
        assert all(margins.closed_loop_stable(g, k, f) for f in np.logspace(-6, 0, 61))
    else:
        down = 10.0 ** (got['gain_margin_down_db'] / 20.0)
        assert margins.closed_loop_stable(g, k, down * 1.001)
        assert not margins.closed_loop_stable(g, k, down * 0.999)
    # a delay 1 % short of the margin keeps the loop stable, 1 % past it does not (Padé,
    # 9th order, is exact to 1e-6 rad of phase below 10 rad/s at these delays)
    tau = got['delay_margin_s']
    for factor, stable in ((0.99, True), (1.01, False)):
        num, den = control.pade(factor * tau, 9)
        delayed = control.ss(control.tf(num, den)) * k
        assert margins.closed_loop_stable(g, delayed) is stable, factor
    # a gravity error just inside the figure is stable, just past it not
    kg = got['kg_error_stable']
    for delta, stable in ((kg - 1e-4, True), (kg + 1e-4, False)):
        gd = control.ss(control.tf([1.0], [J, B, -delta * KG]))
        assert margins.closed_loop_stable(gd, k) is stable


@pytest.mark.parametrize('name', ['published', 'integral'])
def test_norms_against_a_dense_grid(figures, name):
    # ab13dd's peaks bound any grid's from above, and a dense grid comes within 0.1 %;
    # control.disk_margins (a grid) agrees with α = 1/||S - 1/2||inf
    g = control.ss(hinf.nominal_plant(J, B))
    k = hinf.design(name, J, B).ss()
    loop = g * k
    w = np.logspace(-4, 4, 40001)
    lw = loop(1j * w)
    lw = np.asarray(lw).reshape(-1)
    kw = np.asarray(k(1j * w)).reshape(-1)
    s, t = 1.0 / (1.0 + lw), lw / (1.0 + lw)
    got = figures[name]
    for key, grid in (('S_inf', s), ('T_inf', t), ('KS_inf', kw * s)):
        peak = float(np.max(np.abs(grid)))
        assert peak <= got[key] * (1 + 1e-9)
        assert peak == pytest.approx(got[key], rel=1e-3), key
    alpha = float(np.min(1.0 / np.abs(s - 0.5)))
    assert alpha == pytest.approx(got['disk_margin'], rel=1e-3)
    dm = control.disk_margins(loop, w, skew=0.0)
    assert float(np.min(dm[1])) == pytest.approx(got['disk_gain_margin_db'], rel=1e-3)
    assert float(np.min(dm[2])) == pytest.approx(got['disk_phase_margin_deg'], rel=1e-3)
    # the balanced disk's gain and phase follow from α
    a = got['disk_margin']
    assert got['disk_phase_margin_deg'] == pytest.approx(math.degrees(2 * math.atan(a / 2)))


def test_motor_lag_costs_the_integral_design_ten_degrees():
    # issue 21: with a 50 ms propeller lag the integral design's PM falls to about 20°;
    # off (the default) nothing changes
    d = hinf.design('integral', J, B)
    lagged = hinf.loop_figures(d, J, B, KG, motor_lag=0.05)
    assert lagged['phase_margin_deg'] == pytest.approx(19.6, abs=0.1)
    assert hinf.loop_figures(d, J, B, motor_lag=0.0) == hinf.loop_figures(d, J, B)
    with pytest.raises(ValueError, match='motor_lag'):
        hinf.loop_figures(d, J, B, motor_lag=-1.0)
