"""Two scenario runs on one ROS_DOMAIN_ID: each keeps its /clock in its own namespace, so
two different scenarios give the very numbers each gives alone; the same scenario twice
(the same node names): the newcomer is refused with one line, the first run goes on."""

import dataclasses
import os
import subprocess
import sys

import numpy as np
import yaml

from aeropend_bringup.bagtools.analysis import load_series
from aeropend_bringup.scenario import load_scenario, run

SCENARIOS = ('breganon-pi-step', 'yamanaka-profile-nominal')
DURATION = 1.5


def _short(tmp_path, name):
    """A scenario file: the shipped one, shortened."""
    sc = load_scenario(name)
    path = tmp_path / f'{name}.yaml'
    path.write_text(
        yaml.safe_dump(
            {
                'name': sc.name,
                'description': sc.description,
                'rig': sc.rig,
                'duration': DURATION,
                'controller': sc.controller,
                'nodes': sc.nodes,
                'metrics': sc.metrics,
            }
        )
    )
    return path


def _cli(tmp_path, scenario_file, out, domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.Popen(
        [
            sys.executable,
            '-m',
            'aeropend_bringup.cli',
            'scenario',
            str(scenario_file),
            '--out',
            str(out),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_two_different_scenarios_on_one_domain_give_their_own_numbers(tmp_path, ros_domain):
    runs = {n: _cli(tmp_path, _short(tmp_path, n), tmp_path / n, ros_domain) for n in SCENARIOS}
    for name, p in runs.items():
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, f'{name}: {err[-2000:]}'
        assert 'Traceback' not in err
    for name in SCENARIOS:
        alone = run(
            dataclasses.replace(load_scenario(name), duration=DURATION),
            tmp_path / f'{name}-alone',
            in_process=True,
            log=lambda *_: None,
        )
        a, b = load_series(tmp_path / name / 'bag')['encoder'], load_series(alone)['encoder']
        assert np.array_equal(a.t, b.t) and np.array_equal(a.v, b.v), name


def test_the_same_scenario_twice_on_one_domain_is_refused_in_one_line(tmp_path, ros_domain):
    """Issue 25 item 7: the newcomer stopped the run that was there first (a supervisor
    stops on a foreign publisher). The first run goes on to its end; the newcomer,
    started once the first has claimed its namespace, refuses in one line."""
    scenario_file = _short(tmp_path, SCENARIOS[0])
    first = _cli(tmp_path, scenario_file, tmp_path / 'run0', ros_domain)
    try:
        # its first line comes once it holds its output folder and namespace
        assert first.stdout.readline().startswith(SCENARIOS[0]), first.stderr.read()
        newcomer = _cli(tmp_path, scenario_file, tmp_path / 'run1', ros_domain)
        code, err = newcomer.wait(timeout=300), newcomer.communicate()[1]
        assert code == 2 and 'Traceback' not in err, err[-2000:]
        (line,) = [line for line in err.splitlines() if line.strip()]
        assert line.startswith(
            f'aeropend: error: {SCENARIOS[0]}: not started: namespace /breganon_pi_step on '
            f'ROS_DOMAIN_ID={ros_domain} is in use by the run of {SCENARIOS[0]} started at '
        ), line
        out, err = first.communicate(timeout=300)
        assert first.returncode == 0 and 'Traceback' not in err, err[-2000:]
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert load_series(tmp_path / 'run0' / 'bag')['encoder'].t[-1] >= DURATION - 0.1
