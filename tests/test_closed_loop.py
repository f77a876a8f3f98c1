"""The Breganon 2021 loop closed through ROS 2 (nodes in one process, lockstep, recorded).

Launch-free: the scenario runner builds the real node classes in one rclpy Context with an
EventsExecutor (the recorder on its own SingleThreadedExecutor), and the numbers are read
back from the bag it wrote.
"""

import dataclasses
import math

import numpy as np
import pytest

from aeropend_bringup.bagtools.analysis import bag_metrics, load_series
from aeropend_bringup.scenario import load_scenario, run
from aeropend_control import hinf
from aeropend_plant.rig import load_rig


def _run(tmp_path, name, duration, **node_overrides):
    sc = load_scenario(name)
    nodes = {k: dict(v) for k, v in sc.nodes.items()}
    for node, params in node_overrides.items():
        nodes.setdefault(node, {}).update(params)
    sc = dataclasses.replace(sc, duration=duration, nodes=nodes)
    return run(sc, tmp_path, in_process=True, log=lambda *_: None)


def test_pi_step_published_k_matches_paper_through_ros(tmp_path, ros_domain):
    bag = _run(tmp_path / 'pi', 'breganon-pi-step', 3.5)
    series = load_series(bag)
    # Every step of the lockstep run is in the bag, once: 0 .. 3.5 s at 1 kHz.
    for topic in ('encoder', 'reference', 'torque_command', 'applied_torque', 'motor_voltages'):
        assert len(series[topic].t) == 3501, topic
        assert np.all(np.diff(series[topic].t) > 0), topic
    step = bag_metrics(bag, {'kind': 'step', 't_step': 1.0})['step']
    # The reproduction of Fig. 9 on the nonlinear model with the published K.
    assert step['peak'] == pytest.approx(3.391, abs=0.01)
    assert step['overshoot_percent'] == pytest.approx(7.9, abs=0.2)

    # Feedback linearization cancels gravity exactly, so the nonlinear loop through ROS
    # must equal the sampled linear loop of the H-infinity module (same K, same 1 kHz
    # Tustin). The right motor's 0.0037 N m dead band at v_min = 0 is the only difference.
    rig = load_rig('breganon2021')
    linear = hinf.linear_step(
        hinf.published_design(), rig.J, rig.b, amplitude=math.pi, t_final=2.5, dt=1e-3
    )
    assert step['peak'] == pytest.approx(linear['peak'], abs=2e-3)

    # The torque the motor applied is the controller's command wherever no clamp acts.
    cmd, applied = series['torque_command'].v, series['applied_torque'].v
    active = np.abs(cmd) > 0.01
    assert np.max(np.abs(cmd[active] - applied[active])) < 1e-9
    # The left motor needs about 16.2 V for the pi step (Sec. 4, Fig. 9d).
    assert series['motor_voltages'].v[:, 0].max() == pytest.approx(16.2, abs=0.1)


def test_two_lockstep_runs_are_bit_identical(tmp_path, ros_domain):
    a = load_series(_run(tmp_path / 'a', 'breganon-pi-step', 1.3))['encoder']
    b = load_series(_run(tmp_path / 'b', 'breganon-pi-step', 1.3))['encoder']
    assert len(a.t) == len(b.t) == 1301
    assert np.array_equal(a.t, b.t)
    assert np.array_equal(a.v, b.v)  # bit for bit, not approximately
    assert a.v[-1] > 0.2  # and the rod did move after the step


def test_12v_supply_saturates_the_left_motor(tmp_path, ros_domain):
    series = load_series(_run(tmp_path / 's', 'saturation-12v', 2.5))
    volts = series['motor_voltages'].v
    assert volts[:, 0].max() == pytest.approx(12.0, abs=1e-12)  # clamped, not exceeded
    cmd, applied = series['torque_command'].v, series['applied_torque'].v
    # While clamped, the rod feels the 12 V torque of the inverse fit, less than asked.
    from aeropend_plant.motor import CubicFit

    tau_12 = CubicFit(load_rig('breganon2021').left_fit).torque(12.0)
    clamped = volts[:, 0] >= 12.0
    assert clamped.sum() > 50
    assert np.allclose(applied[clamped], tau_12, atol=1e-9)
    assert np.all(cmd[clamped] > tau_12)


# --- thrust lag (rig motor_lag, issue 21) ----------------------------------------------


class _StepCommand:
    """An open-loop 'controller': 0 until sample k0, then ``u`` (through the real loop)."""

    dt = 1e-3

    def __init__(self, u, k0):
        self.u, self.k0, self.k = u, k0, 0

    def step(self, theta, omega, r):
        self.k += 1
        return (self.u if self.k > self.k0 else 0.0), 0


def _lagged(motor_lag):
    from aeropend_plant.rig import rig_defaults, rig_from_params

    return rig_from_params({**rig_defaults('breganon2021'), 'motor_lag': motor_lag})


@pytest.mark.parametrize('motor_lag', [0.05, 0.02])
def test_lagged_torque_reaches_63_percent_after_one_time_constant(motor_lag):
    # Through the offline closed loop (simulation.simulate: the motors' allocation, then
    # the plant node's Pendulum): a 0.4 N m step command at t = 0.2 s. The applied torque
    # (the motors after the clamp) steps at once; the torque the rod gets follows
    # 1 - e^(-t/T): 63.2 % after one T, 95.0 % after three, exactly at every sample (the lag
    # is integrated in closed form), and the left motor's fit holds 0.4 N m unclamped.
    from aeropend_control.simulation import simulate

    k0, dt = 200, 1e-3
    res = simulate(
        _lagged(motor_lag), _StepCommand(0.4, k0), lambda t: 0.0, 1.0, theta_init=math.pi
    )
    assert np.all(res.u[k0:] == pytest.approx(0.4, abs=1e-12)) and np.all(res.u[:k0] == 0.0)
    n = int(round(motor_lag / dt))
    assert res.thrust[k0 + n] / 0.4 == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)
    assert res.thrust[k0 + 3 * n] / 0.4 == pytest.approx(1.0 - math.exp(-3.0), abs=1e-12)
    t = dt * np.arange(res.t.size - k0)
    np.testing.assert_allclose(res.thrust[k0:], 0.4 * (1.0 - np.exp(-t / motor_lag)), atol=1e-13)
    # Without the lag the rod gets the applied torque from the sample it is applied.
    instant = simulate(_lagged(0.0), _StepCommand(0.4, k0), lambda t: 0.0, 1.0, theta_init=math.pi)
    assert np.array_equal(instant.thrust[1:], instant.u[:-1])
    # And the rod lags accordingly: θ - π from rest under a lagged step is the instant
    # response delayed by about T (the lag's area e^(-t/T) = T of torque-time missing),
    # so the lagged rod is below it.
    late = res.theta[k0 + 300] - math.pi
    assert 0.0 < late < instant.theta[k0 + 300] - math.pi


def test_lagged_pi_step_offline_differs_from_the_papers():
    # With 50 ms of lag the published K's π step overshoots more than the paper's 7.9 %
    # (phase lost at crossover: 60.6° -> 56.2° in hinf.loop_figures); without, it is the
    # paper's run bit for bit (the same simulate, the same Pendulum, motor_lag 0).
    from aeropend_control.simulation import simulate

    rig = load_rig('breganon2021')

    def run(r):
        loop = hinf.FeedbackLinearizedHinf(hinf.published_design(), rig.k_g, 1e-3)
        return simulate(r, loop, lambda t: math.pi if t >= 1.0 else 0.0, 4.0)

    base, same, lag = run(rig), run(_lagged(0.0)), run(_lagged(0.05))
    assert np.array_equal(base.theta, same.theta) and np.array_equal(base.u, same.u)
    over = lambda res: 100.0 * (res.theta.max() - math.pi) / math.pi  # noqa: E731
    assert over(base) == pytest.approx(7.9, abs=0.2)
    assert over(lag) > over(base) + 0.5


def test_lagged_graph_run_is_the_offline_loop(tmp_path, ros_domain):
    # The plant node with rig.motor_lag 0.05 and simulation.simulate advance the same
    # Pendulum: the graph's encoder is the offline θ, sample for sample, bit for bit.
    from aeropend_control.simulation import simulate

    # (the scenario breganon-pi-step-lag: the paper's π step with plant rig.motor_lag 0.05)
    assert load_scenario('breganon-pi-step-lag').nodes['plant']['rig.motor_lag'] == 0.05
    bag = _run(tmp_path / 'lag', 'breganon-pi-step-lag', 2.5)
    enc = load_series(bag)['encoder']
    rig = load_rig('breganon2021')
    loop = hinf.FeedbackLinearizedHinf(hinf.published_design(), rig.k_g, 1e-3)
    off = simulate(_lagged(0.05), loop, lambda t: math.pi if t >= 1.0 else 0.0, 2.501)
    assert len(enc.t) == 2501
    assert np.array_equal(enc.v, off.theta)
    assert 2.5 < enc.v[-1] < 3.0  # it stepped, slower than without the lag (3.39 at 2.5 s)


def test_the_batch_refuses_a_lagged_rig():
    # The batch's plant is rk4_step without the lag: it says so rather than ignore it.
    from aeropend_control.simulation.batch import RigArrays

    assert len(RigArrays.of([_lagged(0.0)])) == 1
    with pytest.raises(ValueError, match='motor_lag'):
        RigArrays.of([_lagged(0.0), _lagged(0.05)])
