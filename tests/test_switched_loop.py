"""The Yamanaka 2024 switched controller closed through ROS (in-process, lockstep)."""

import dataclasses

import numpy as np

from aeropend_bringup.bagtools.analysis import bag_metrics, load_series
from aeropend_bringup.scenario import load_scenario, run
from aeropend_control import switched
from aeropend_control.reference import make_profile
from aeropend_plant.rig import load_rig


def test_switched_node_tracks_a_step_and_equals_the_offline_loop(tmp_path, ros_domain):
    """Start at the first reference (no initial transient), step 0.349 -> 0.5235 rad at
    t = 1 s with the published gains: tracking as in Sec. 4, and the ROS run is the
    ROS-free closed loop of the same controller, sample for sample."""
    base = load_scenario('yamanaka-profile-nominal')
    nodes = {k: dict(v) for k, v in base.nodes.items()}
    nodes['plant']['initial_angle'] = 0.349
    nodes['reference'] = {'times': [1.0], 'values': [0.5235], 'initial': 0.349}
    sc = dataclasses.replace(base, duration=6.0, nodes=nodes)
    bag = run(sc, tmp_path, in_process=True, log=lambda *_: None)

    metrics = bag_metrics(bag, {'kind': 'step', 't_step': 1.0})
    step = metrics['step']
    assert step['overshoot_percent'] <= 1.0
    assert abs(step['steady_state_error']) < 1e-3
    # sigma switches among several gains, and every sample has one
    series = load_series(bag)
    assert len(series['switching_index'].t) == len(series['encoder'].t) == 6001
    assert len(metrics['switching']['fractions']) >= 3

    # The same loop without ROS: same plant, controller, actuator and reference.
    rig = load_rig('yamanaka2024')
    controller = switched.SwitchedController(switched.published_design(), dt=1e-3)
    profile = make_profile([1.0], [0.5235], 0.349)
    offline = switched.simulate(rig, controller, profile.value, 6.0, theta_init=0.349)
    assert np.max(np.abs(series['encoder'].v[:6000] - offline.theta)) < 1e-12
    assert np.array_equal(series['switching_index'].v[:6000], offline.sigma)
    assert np.max(np.abs(series['applied_torque'].v[:6000] - offline.u)) < 1e-12
