"""Two scenario runs on one ROS_DOMAIN_ID: each keeps its /clock in its own namespace, so
two different scenarios give the very numbers each gives alone; the same scenario twice
(the same node names) is refused with one line instead of mixing its samples."""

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
    scenario_file = _short(tmp_path, SCENARIOS[0])
    runs = [_cli(tmp_path, scenario_file, tmp_path / f'run{i}', ros_domain) for i in range(2)]
    results = [(p.wait(timeout=300), p.communicate()[1]) for p in runs]
    refused = [err for code, err in results if code != 0]
    assert refused, 'two runs of one scenario on one domain both went through'
    for err in refused:
        lines = [line for line in err.splitlines() if line.startswith('aeropend: error')]
        assert len(lines) == 1 and 'shares this domain' in lines[0], err[-2000:]
        assert 'Traceback' not in err
