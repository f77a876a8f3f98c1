"""When the model is wrong: gravity mismatch, a torque bias, and the integral H∞ design.

Breganon 2021's own numbers disagree about gravity: the identified a2 = 33.257 (eq. 2.15)
gives a2 J = 0.9380 N m, the masses (m1 l1 + m2 l2) g = 0.9143 N m. With the plant on one
and the controller on the other, or a constant 0.005 N m on the rod, the published K
(eq. 3.18, zero-frequency gain 0.0016 N m/rad) does not settle at π; the integral design
(``hinf.integral_design``) does, within 1 mrad in 10 s. Through ROS: nodes in one process,
lockstep, numbers read from the bag.
"""

import dataclasses
import math

import numpy as np
import pytest

from aeropend_bringup.bagtools.analysis import load_series
from aeropend_bringup.scenario import ScenarioError, load_scenario, run, with_controller
from aeropend_control import hinf
from aeropend_plant.model import TorqueDisturbance
from aeropend_plant.rig import load_rig, rig_from_params

RIG = load_rig('breganon2021')
J, B = RIG.J, RIG.b


@pytest.fixture(scope='module')
def integral():
    return hinf.design('integral', J, B)


# ------------------------------------------------------------------ the mismatch itself
def test_identified_gravity_term_is_2_6_percent_above_the_masses():
    identified = rig_from_params(dict(RIG.params, name='x', model=RIG.model, k_g=33.257 * J))
    assert RIG.k_g == pytest.approx(0.914292, rel=1e-6)
    assert identified.k_g == pytest.approx(0.93799, abs=1e-5)
    assert identified.k_g / RIG.k_g - 1 == pytest.approx(0.026, abs=0.001)
    assert identified.J == RIG.J  # only gravity moves
    sc = load_scenario('breganon-mismatch-gravity')
    assert sc.nodes['plant']['rig.k_g'] == pytest.approx(identified.k_g, abs=1e-8)
    assert 'rig.k_g' not in sc.nodes['hinf']  # the controller keeps the masses'


def test_torque_disturbance_is_piecewise_constant():
    d = TorqueDisturbance((0.0, 5.0), (0.005, -0.01))
    assert [d.at(t) for t in (0.0, 4.999, 5.0, 100.0)] == [0.005, 0.005, -0.01, -0.01]
    assert TorqueDisturbance((1.0,), (0.2,)).at(0.5) == 0.0
    assert not TorqueDisturbance() and TorqueDisturbance((0.0,), (0.005,))
    for times, values in (
        ((0.0, 1.0), (0.1,)),
        ((1.0, 0.5), (0.1, 0.2)),
        ((0.0,), (math.nan,)),
        ((-1.0,), (0.1,)),
    ):
        with pytest.raises(ValueError, match='disturbance'):
            TorqueDisturbance(times, values)


def test_scenarios_say_which_mismatch_ran():
    assert load_scenario('breganon-pi-step').mismatch() == 'none'
    assert load_scenario('breganon-mismatch-gravity').mismatch() == (
        "plant k_g = 0.937991 (controllers: the rig file's)"
    )
    assert load_scenario('breganon-torque-bias-integral').mismatch() == (
        'torque disturbance [0.005] N m from t = [0.0] s'
    )
    both = load_scenario('breganon-staircase-mismatch').mismatch()
    assert 'k_g' in both and 'torque disturbance' in both


def test_another_controller_from_the_command_line():
    sc = with_controller(load_scenario('breganon-torque-bias'), 'hinf:integral')
    assert sc.controller == 'hinf' and sc.nodes['hinf']['design'] == 'integral'
    assert sc.nodes['plant'] == load_scenario('breganon-torque-bias').nodes['plant']
    sw = with_controller(load_scenario('breganon-pi-step'), 'switched')
    assert sw.controller == 'switched' and 'hinf' not in sw.nodes
    assert sw.nodes['switched']['theta0'] == math.pi  # linearized where the rod ends
    for bad in ('lqr', 'hinf:lqr', 'switched:central'):
        with pytest.raises(ScenarioError, match='--controller'):
            with_controller(load_scenario('breganon-pi-step'), bad)
    with pytest.raises(ScenarioError, match='swaps'):
        with_controller(load_scenario('breganon-swap'), 'hinf')


# ------------------------------------------------------------------ the design (ROS-free)
def test_integral_design_gamma_stability_and_margins(integral):
    figures = {
        name: hinf.loop_figures(hinf.design(name, J, B), J, B)
        for name in ('published', 'integral')
    }
    print(
        f'integral: gamma = {integral.gamma:.5f}, four-block norm '
        f'{hinf.four_block_norm(integral, J, B):.5f}; {figures}'
    )
    # sb10fd's central controller at 1.1 gamma_opt; its bound holds on the TRUE plant
    assert integral.gamma == pytest.approx(1.1 * 0.10351, rel=1e-3)
    assert hinf.four_block_norm(integral, J, B) <= integral.gamma
    # the published K cancels the plant's integrator: unbounded on the disturbance blocks
    assert hinf.four_block_norm(hinf.published_design(), J, B) > 1e3
    pub, ours = figures['published'], figures['integral']
    # |G S(j0)| = 1 / K(0): the steady angle error per N m of constant disturbance
    assert pub['GS0'] == pytest.approx(632.7, rel=1e-3)
    assert ours['K0'] == pytest.approx(81.2, rel=1e-2)  # 1/K(0) = 0.0123 rad per N m
    assert ours['GS0'] == pytest.approx(1 / ours['K0'])
    # stable, with margins a rig can live with (two integrators in the loop: a gain
    # drop destabilizes too, which gain_margin_db reports as negative)
    assert ours['phase_margin_deg'] == pytest.approx(29.4, abs=0.1)
    assert ours['S_inf'] == pytest.approx(2.04, abs=0.01)
    assert ours['KS_inf'] == pytest.approx(0.935, abs=0.005)
    assert ours['gain_margin_db'] == pytest.approx(-11.15, abs=0.05)
    assert pub['phase_margin_deg'] == pytest.approx(60.6, abs=0.1)


def test_integral_linear_pi_step_within_ten_percent(integral):
    cont = hinf.linear_step(integral, J, B)
    sampled = hinf.linear_step(integral, J, B, dt=1e-3)
    assert 3 < cont['overshoot_percent'] < 10
    assert sampled['overshoot_percent'] == pytest.approx(cont['overshoot_percent'], abs=0.2)
    # without its prefilter the same feedback overshoots by over 40 %
    bare = dataclasses.replace(integral, prefilter=None)
    assert hinf.linear_step(bare, J, B)['overshoot_percent'] > 40


def test_prefilter_starts_at_rest():
    f = hinf.ReferencePrefilter(hinf.design('integral', J, B), 1e-3)
    assert [f.step(1.25) for _ in range(3)] == pytest.approx([1.25] * 3, abs=1e-12)
    f.reset()  # a new timeline: at rest again at its first reference
    assert f.step(-0.5) == pytest.approx(-0.5, abs=1e-12)
    assert hinf.ReferencePrefilter(hinf.published_design(), 1e-3).step(0.7) == 0.7


# ------------------------------------------------------------------ through ROS
def _theta(tmp_path, name, duration, controller=None):
    sc = load_scenario(name)
    if controller:
        sc = with_controller(sc, controller)
    sc = dataclasses.replace(sc, duration=duration)
    enc = load_series(run(sc, tmp_path, in_process=True, log=lambda *_: None))['encoder']
    return enc.t, enc.v


@pytest.mark.parametrize(
    'name, at_11s', [('breganon-mismatch-gravity', 2.1195), ('breganon-torque-bias', 3.4971)]
)
def test_published_k_does_not_settle_under_mismatch(tmp_path, ros_domain, name, at_11s):
    # 11 s: 10 s after the step. The mismatch makes the loop unstable (a pole near +0.2/s:
    # the rod falls back towards 1.27 rad by t = 60 s); the bias is met only by the
    # slow mode at -3e-4/s (0.41 rad off at t = 60 s). Values of the ROS-free loop.
    t, theta = _theta(tmp_path, name, 11.0)
    assert theta[-1] == pytest.approx(at_11s, abs=2e-3)
    assert abs(theta[-1] - math.pi) > 0.3


@pytest.mark.parametrize(
    'name', ['breganon-mismatch-gravity-integral', 'breganon-torque-bias-integral']
)
def test_integral_design_settles_within_a_milliradian_in_ten_seconds(tmp_path, ros_domain, name):
    t, theta = _theta(tmp_path, name, 12.0)
    after = t >= 11.0  # 10 s after the step at t = 1 s, to the end
    print(f'{name}: max |theta - pi| from t = 11 s: {np.max(np.abs(theta[after] - math.pi)):.2e}')
    assert np.max(np.abs(theta[after] - math.pi)) < 1e-3
    assert np.max(theta) < 1.10 * math.pi


def test_integral_nominal_pi_step_within_ten_percent(tmp_path, ros_domain):
    t, theta = _theta(tmp_path, 'breganon-pi-step', 6.0, 'hinf:integral')
    overshoot = 100 * (np.max(theta) / math.pi - 1)
    assert 3 < overshoot < 10
