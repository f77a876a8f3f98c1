"""Yamanaka 2024 Sec. 4 through ROS: the eq. 17 profile with the published gains, read
back from the bags of the three yamanaka-profile-* scenarios (shortened to 22 s: the
first segment, one up-step and one down-step)."""

import dataclasses

import numpy as np
import pytest

from aeropend_bringup.bagtools.analysis import bag_metrics, load_series
from aeropend_bringup.scenario import load_scenario, run

# (scenario, overshoot limit after the first step [%], the independent reproduction)
CASES = [
    ('yamanaka-profile-nominal', 1.0),
    ('yamanaka-profile-u0min', 1.0),
    ('yamanaka-profile-u0max', 3.5),
]


@pytest.mark.parametrize('name,limit', CASES)
def test_eq17_profile_through_ros(tmp_path, ros_domain, name, limit):
    sc = dataclasses.replace(load_scenario(name), duration=22.0)
    bag = run(sc, tmp_path, in_process=True, log=lambda *_: None)
    m = bag_metrics(bag, sc.metrics)
    steps = m['steps']
    assert [round(s['r_final'], 4) for s in steps] == [0.5235, 0.3490]
    for s in steps:
        assert s['overshoot_percent'] <= limit, s
    # Steady-state error at the end of each 10 s segment.
    series = load_series(bag)
    t, y = series['encoder'].t, series['encoder'].v
    for t_end, r in ((10.0, 0.3490), (20.0, 0.5235)):
        k = np.searchsorted(t, t_end) - 1
        assert abs(r - y[k]) < 1e-4, (t_end, r - y[k])
    # The first step from theta(0) = 0, far from theta0, overshoots a lot (47-84 %).
    assert 40.0 < m['initial_step']['overshoot_percent'] < 90.0
    # sigma really switches, among several gains.
    fractions = m['switching']['fractions']
    assert len(fractions) >= 3 and max(fractions.values()) < 0.99
    assert m['switching']['switches'] > 10
