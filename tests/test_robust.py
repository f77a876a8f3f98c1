"""Issue 21's robust design (``design:=robust``, ``aeropend_control.robust``) and the
reference-model prefilter: every frequency-domain target row, the tuner, and F = T_d / T.

Tolerances: each target is a bound, so a row is held to the bound itself; the design's own
figures are held to the digits the README prints, to 1 % (a figure that moved that much is
another design, though every bound could still hold).
"""

import math

import control
import numpy as np
import pytest

from aeropend_control import hinf, robust
from aeropend_plant.rig import load_rig

RIG = load_rig('breganon2021')
J, B, KG = RIG.J, RIG.b, RIG.k_g


@pytest.fixture(scope='module')
def design():
    return hinf.design('robust', J, B)


@pytest.fixture(scope='module')
def figures(design):
    return hinf.loop_figures(design, J, B, KG)


def test_meets_every_frequency_domain_target(figures):
    f = figures
    assert f['phase_margin_deg'] >= 45.0
    # no gain rise destabilizes the continuous loop (relative degree 2, phase above -180°)
    assert f['gain_margin_up_db'] is None or f['gain_margin_up_db'] >= 15.0
    assert f['gain_margin_down_db'] <= -12.0
    assert f['disk_gain_margin_db'] >= 7.5 and f['disk_phase_margin_deg'] >= 45.0
    assert f['S_inf'] <= 1.4 and f['T_inf'] <= 1.6
    assert f['KS_inf'] <= 2.0
    assert f['delay_margin_s'] >= 0.2
    assert f['kg_error_stable'] >= 0.15
    assert f['GS0'] == 0.0  # a pure integrator: no steady error under a constant torque


def test_figures_to_the_printed_digits(figures):
    want = dict(
        phase_margin_deg=50.56,
        gain_margin_down_db=-15.13,
        disk_gain_margin_db=8.224,
        disk_phase_margin_deg=47.59,
        S_inf=1.267,
        T_inf=1.532,
        KS_inf=1.944,
        delay_margin_s=0.2108,
        kg_error_stable=0.2075,
    )
    for key, value in want.items():
        assert figures[key] == pytest.approx(value, rel=1e-2), key


def test_no_upward_gain_destabilizes(design):
    g = control.ss(hinf.nominal_plant(J, B))
    from aeropend_control import margins

    assert all(margins.closed_loop_stable(g, design.ss(), k) for k in np.logspace(0, 4, 41))


def test_stored_gains_are_what_the_tuner_returns():
    # Nelder-Mead from the stored gains stays there: they are a (local) optimum of the
    # tuning problem, not numbers picked by hand
    gains, cost = robust.tune_pidf(J, B, maxiter=400)
    assert gains == pytest.approx(robust.ROBUST_GAINS, rel=1e-3)
    assert cost == pytest.approx(robust.tuning_cost(np.log(robust.ROBUST_GAINS), J, B))
    # and every bound holds there (no penalty: the cost is the 1 mrad time itself)
    grid = robust._grid_figures(np.array(robust.ROBUST_GAINS), J, B)
    assert cost == pytest.approx(grid['bias_within_1mrad_s'])
    assert grid['bias_peak_rad'] <= 0.019 and grid['bias_within_1mrad_s'] <= 2.5


def test_tuner_grid_agrees_with_the_exact_figures(figures):
    grid = robust._grid_figures(np.array(robust.ROBUST_GAINS), J, B)
    for key in ('S_inf', 'T_inf', 'KS_inf', 'disk_margin', 'phase_margin_deg'):
        assert grid[key] == pytest.approx(figures[key], rel=2e-3), key
    assert grid['delay_margin_s'] == pytest.approx(figures['delay_margin_s'], rel=5e-3)
    assert grid['gain_margin_down_db'] == pytest.approx(figures['gain_margin_down_db'], abs=0.1)


def test_bias_response_of_the_tuner_is_the_linear_loops():
    # the tuner's eigenvalue step against python-control's simulation of G S
    g = control.ss(hinf.nominal_plant(J, B))
    k = robust.pidf(*robust.ROBUST_GAINS).ss()
    gs = control.feedback(g, k)
    t = np.linspace(0.0, 8.0, 8001)
    y = robust.BIAS * np.asarray(control.step_response(gs, t).outputs).reshape(-1)
    grid = robust._grid_figures(np.array(robust.ROBUST_GAINS), J, B)
    assert float(np.max(np.abs(y))) == pytest.approx(grid['bias_peak_rad'], rel=1e-6)


def test_reference_model_makes_r_to_theta_the_model(design):
    # on the nominal plant T F = T_d, whatever K: compare the frequency responses
    w = np.logspace(-2, 2, 200)
    td = robust.reference_model()
    for name in ('published', 'integral', 'robust'):
        d = hinf.design(name, J, B, 'model')
        g = control.ss(hinf.nominal_plant(J, B))
        t = control.feedback(g * d.ss(), 1) * d.prefilter.ss()
        assert np.max(np.abs(t(1j * w) - td(1j * w))) < 1e-6, name
        assert np.max(d.prefilter.ss().poles().real) < 0.0
    # the π step of T_d (ω = 6): no overshoot, 2 % settling 1.51 s
    step = hinf.linear_step(design, J, B, dt=1e-3)
    assert step['overshoot_percent'] < 0.01
    t, theta = step['t'], step['theta']
    outside = np.flatnonzero(np.abs(theta - math.pi) > 0.02 * math.pi)
    assert t[outside[-1]] == pytest.approx(1.51, abs=0.01)


def test_prefilter_choices(design):
    # the integral design keeps its own zero-cancelling prefilter by default (the
    # README's numbers), and takes either of the others on request
    own = hinf.design('integral', J, B)
    zeros = hinf.design('integral', J, B, 'zeros')
    np.testing.assert_array_equal(own.prefilter.A, zeros.prefilter.A)
    assert hinf.design('integral', J, B, 'none').prefilter is None
    assert hinf.linear_step(hinf.design('integral', J, B, 'none'), J, B)[
        'overshoot_percent'
    ] == pytest.approx(62.4, abs=0.1)  # the one-DOF overshoot (issue 21's correction)
    assert hinf.design('published', J, B).prefilter is None
    with pytest.raises(ValueError, match='prefilter'):
        hinf.design('robust', J, B, 'bogus')
    # the zeros of K the integral design's prefilter cancels (README correction)
    poles = np.sort_complex(own.prefilter.ss().poles())
    assert poles == pytest.approx([-1.0533 - 0.9528j, -1.0533 + 0.9528j], abs=1e-3)


def test_pidf_rejects_bad_gains():
    for bad in ((0.0, 1.0, 1.0, 1.0), (1.0, -1.0, 1.0, 1.0), (1.0, 1.0, 1.0, math.nan)):
        with pytest.raises(ValueError, match='PIDF'):
            robust.pidf(*bad)


def test_design_hinf_json_prints_the_robust_rows_as_strict_json(capsys):
    import json

    from aeropend_bringup.cli import main

    assert main(['design', 'hinf', '--json', '--design', 'robust']) == 0

    def reject(name):
        raise ValueError(f'not strict JSON: {name}')

    row = json.loads(capsys.readouterr().out, parse_constant=reject)
    assert row['design'] == 'robust' and row['K0'] is None and row['GS0'] == 0.0
    assert row['gain_margin_up_db'] is None
    assert row['phase_margin_deg'] == pytest.approx(50.56, abs=0.01)
    assert row['kg_error_stable'] == pytest.approx(0.2075, abs=5e-4)
    assert row['prefilter'] is not None


def test_lagged_top_instability_of_the_integral_design_is_the_nonlinear_loops():
    # hinf.lagged_plant at θ = π with a 50 ms thrust lag: the integral K's closed loop has
    # poles at +0.294 ± 3.164j. The offline nonlinear loop (FL, Tustin at 1 kHz, the plant
    # node's Pendulum with motor_lag 0.05, ideal actuator) from 0.1 mrad off the top grows
    # at that rate: 0.306 1/s measured, the sample-and-hold's half sample of delay adding
    # a little (tolerance 0.02); and it swings at 3.16 rad/s (period 1.99 s).
    from aeropend_control.simulation import simulate
    from aeropend_plant.rig import rig_defaults, rig_from_params

    rig = load_rig('breganon2021')
    d = hinf.design('integral', rig.J, rig.b)
    g = control.ss(hinf.lagged_plant(rig.J, rig.b, 0.05, rig.k_g, math.pi))
    poles = control.feedback(control.ss([], [], [], [[1.0]]), g * d.ss()).poles()
    top = max(poles, key=lambda z: z.real)
    assert top.real == pytest.approx(0.2937, abs=1e-4) and abs(top.imag) == pytest.approx(
        3.164, abs=1e-3
    )
    lagged = rig_from_params({**rig_defaults('breganon2021'), 'motor_lag': 0.05})
    loop = hinf.FeedbackLinearizedHinf(d, rig.k_g, 1e-3)
    res = simulate(
        lagged, loop, lambda t: math.pi, 20.0, theta_init=math.pi + 1e-4, actuator='ideal'
    )
    e = np.abs(res.theta - math.pi)
    peak = [e[k - 2000 : k].max() for k in (10000, 20000)]  # an envelope: a period's max
    assert math.log(peak[1] / peak[0]) / 10.0 == pytest.approx(top.real, abs=0.02)
    # (and with the paper's instant thrust the same start settles back to the top)
    instant = simulate(
        rig,
        hinf.FeedbackLinearizedHinf(d, rig.k_g, 1e-3),
        lambda t: math.pi,
        20.0,
        theta_init=math.pi + 1e-4,
        actuator='ideal',
    )
    assert abs(instant.theta[-1] - math.pi) < 1e-6
