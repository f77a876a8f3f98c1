"""Issue 21's time-domain rows through the graph: the robust design's scenarios and the
motor outage (nodes in one process, lockstep, so deterministic; numbers from the bag, by
``analysis.bag_metrics`` as ``aeropend metrics`` prints them, or from its encoder series).

Tolerances: each target row is a bound and is held to it; the figures the README prints
(lockstep: the same run gives the same bag) are held to a few percent, what a change of
discretization or actuator detail would move them by.
"""

import dataclasses
import math

import numpy as np
import pytest

from aeropend_bringup.bagtools.analysis import bag_metrics, load_series
from aeropend_bringup.scenario import load_scenario, run


def _run(tmp_path, sc, duration=None):
    if duration is not None:
        sc = dataclasses.replace(sc, duration=duration)
    return run(sc, tmp_path, in_process=True, log=lambda *_: None)


def _with(sc, node, **params):
    nodes = {k: dict(v) for k, v in sc.nodes.items()}
    nodes[node].update(params)
    return dataclasses.replace(sc, nodes=nodes)


def _last_outside(t, theta, t0, band, target=math.pi):
    after = t >= t0
    out = np.flatnonzero(np.abs(theta[after] - target) > band)
    return float(t[after][out[-1]] - t0) if out.size else 0.0


def test_robust_pi_step(tmp_path, ros_domain):
    # target: overshoot <= 1 %, 2 % settling <= 1.6 s, peak torque <= 0.9 N m
    bag = _run(tmp_path, load_scenario('breganon-pi-step-robust'), 6.0)
    step = bag_metrics(bag, load_scenario('breganon-pi-step-robust').metrics)
    print(step)
    s = step['step']
    assert s['overshoot_percent'] <= 1.0
    assert s['settling_time'] <= 1.6
    assert step['peak_torque'] <= 0.9
    assert s['settling_time'] == pytest.approx(1.50, abs=0.03)


def test_robust_pi_step_under_the_gravity_mismatch(tmp_path, ros_domain):
    # target: overshoot <= 2 %, settling <= 1.7 s, within 1 mrad for good <= 6 s
    sc = load_scenario('breganon-mismatch-gravity-robust')
    bag = _run(tmp_path, sc, 8.0)
    s = bag_metrics(bag, sc.metrics)['step']
    enc = load_series(bag)['encoder']
    within = _last_outside(enc.t, enc.v, 1.0, 1e-3)
    print(s, within)
    assert s['overshoot_percent'] <= 2.0
    assert s['settling_time'] <= 1.7
    assert within <= 6.0
    assert within == pytest.approx(5.64, abs=0.2)


def test_robust_bias_at_the_top(tmp_path, ros_domain):
    # the rod at rest at π, 0.005 N m on it from t = 1 s; target: peak <= 20 mrad, within
    # 0.01 rad <= 1.7 s, within 1 mrad <= 2.5 s, zero steady state
    sc = load_scenario('breganon-torque-bias-robust')
    sc = _with(sc, 'plant', initial_angle=math.pi, disturbance_times=[1.0])
    sc = _with(sc, 'reference', initial=math.pi)
    enc = load_series(_run(tmp_path, sc, 6.0))['encoder']
    dev = np.abs(enc.v[enc.t >= 1.0] - math.pi)
    t10, t1 = (_last_outside(enc.t, enc.v, 1.0, band) for band in (0.01, 1e-3))
    print(f'bias at the top: peak {dev.max():.4f} rad, within 10 mrad {t10} s, 1 mrad {t1} s')
    assert dev.max() <= 0.020 and t10 <= 1.7 and t1 <= 2.5
    assert dev.max() == pytest.approx(0.0170, abs=0.0005)
    assert abs(enc.v[-1] - math.pi) < 1e-4  # 4 s after the bias came on


def test_motor_outage_at_the_top(tmp_path, ros_domain):
    # both motors off from 11 to 12 s; target: within 0.05 rad for good <= 3 s after
    sc = load_scenario('breganon-outage-robust')
    bag = _run(tmp_path, sc, 16.0)
    series = load_series(bag)
    enc, applied = series['encoder'], series['applied_torque']
    during = (applied.t >= 11.0) & (applied.t < 12.0)
    assert np.all(np.asarray(applied.v)[during] == 0.0)  # the outage is the motors'
    back = _last_outside(enc.t, enc.v, 12.0, 0.05)
    print(f'outage: back within 0.05 rad {back:.3f} s after')
    assert back <= 3.0
    assert back == pytest.approx(2.28, abs=0.2)


def _yamanaka_outage_peak(tmp_path, anti_windup):
    sc = _with(load_scenario('yamanaka-outage'), 'switched', anti_windup=anti_windup)
    enc = load_series(_run(tmp_path, sc, 19.0))['encoder']
    return float(np.max(enc.v[enc.t >= 16.0])) - 0.5235


def test_switched_anti_windup_in_an_outage(tmp_path, ros_domain):
    # Issue 21: a 1 s outage at r = 0.5235 winds the integral state up. With the node's
    # conditional integration (the applied torque fell short) the rod overshoots by
    # +0.13 rad, as the simulation; without it (anti_windup:=false) +0.33 rad: the
    # law still stops integrating while its own command is at the clamp, so not the
    # issue's +0.83, which integrated through the clamp too
    with_aw = _yamanaka_outage_peak(tmp_path / 'on', True)
    without = _yamanaka_outage_peak(tmp_path / 'off', False)
    print(f'yamanaka outage overshoot: {with_aw:.3f} rad with anti-windup, {without:.3f} without')
    assert with_aw == pytest.approx(0.13, abs=0.03)
    assert without == pytest.approx(0.33, abs=0.03)
    assert without > 2 * with_aw
