"""The ROS graph split across two hosts: two network namespaces of this machine joined by a
veth pair, DDS discovery between them over UDP, plant, motor, viz and recorder in one,
reference and hinf in the other. Lockstep makes the network irrelevant to the result: the
bag's π step is the one of a single-process run, bit for bit."""

import os
import re
import shlex
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml

from aeropend_bringup.bagtools.analysis import load_series
from aeropend_bringup.scenario import load_scenario, run, scenario_files

REMOTE = ('reference', 'hinf')


def _ip(*args, check=True):
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check)


@pytest.fixture
def two_hosts(ros_domain):
    """Namespaces ``<a>`` (10.231.k.1) and ``<b>`` (10.231.k.2) on a veth pair, with a
    multicast route (DDS discovery) on each side; removed afterwards."""
    tag = os.getpid() % 200
    a, b = f'aeropend_a{tag}', f'aeropend_b{tag}'
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root (ip netns add)')
    made = _ip('netns', 'add', a, check=False)
    if made.returncode != 0:
        pytest.skip(f'network namespaces are not permitted here: {made.stderr.strip()}')
    try:
        _ip('netns', 'add', b)
        _ip(
            'link',
            'add',
            f'veth{tag}a',
            'netns',
            a,
            'type',
            'veth',
            'peer',
            f'veth{tag}b',
            'netns',
            b,
        )
        for ns, dev, addr in ((a, f'veth{tag}a', 1), (b, f'veth{tag}b', 2)):
            _ip('-n', ns, 'addr', 'add', f'10.231.{tag}.{addr}/24', 'dev', dev)
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'link', 'set', dev, 'up', 'multicast', 'on')
            _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)
        yield a, b
    finally:
        _ip('netns', 'del', a, check=False)
        _ip('netns', 'del', b, check=False)


def _short_pi_step(tmp_path):
    doc = yaml.safe_load(scenario_files()['breganon-pi-step'].read_text())
    doc['duration'] = 2.0
    path = tmp_path / 'pi-step-2s.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_the_pi_step_across_two_hosts_is_the_one_on_one_host(tmp_path, two_hosts, monkeypatch):
    a, b = two_hosts
    # what two machines would have: UDP only (no shared memory between hosts; here /dev/shm
    # is shared, so it is switched off to use the veth). The runner takes discovery to the
    # subnet itself when nodes are remote, and says so in the commands it prints.
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE')
    monkeypatch.setenv('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
    scenario = _short_pi_step(tmp_path)
    runner = subprocess.Popen(
        [
            'ip',
            'netns',
            'exec',
            a,
            sys.executable,
            '-m',
            'aeropend_bringup.cli',
            'scenario',
            str(scenario),
            '--out',
            str(tmp_path / 'split'),
            '--remote',
            *REMOTE,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    remote, lines = [], []
    try:
        for line in runner.stdout:  # the runner says how to start what it does not
            lines.append(line)
            m = re.match(r'\s*remote: (.*)$', line)
            if m:
                # (`VAR=value ... command`, as a shell takes it: env does the same)
                remote.append(
                    subprocess.Popen(
                        ['ip', 'netns', 'exec', b, 'env', *shlex.split(m.group(1))],
                        stdout=subprocess.DEVNULL,
                        stderr=subprocess.STDOUT,
                        start_new_session=True,
                    )
                )
            if len(remote) == len(REMOTE):
                break
        out, _ = runner.communicate(timeout=240)
        lines.append(out)
    finally:
        for p in [runner, *remote]:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
    text = ''.join(lines)
    assert runner.returncode == 0, text[-3000:]
    assert len(remote) == len(REMOTE) and all(p.returncode == 0 for p in remote), text
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET' in text and 'stop reference, hinf' in text
    # the same run on one host, in one process (this host's traffic back on loopback)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.delenv('FASTDDS_BUILTIN_TRANSPORTS')
    sc = load_scenario(str(scenario))
    here = run(sc, tmp_path / 'here', in_process=True, log=lambda *_: None)
    split, one = load_series(tmp_path / 'split' / 'bag'), load_series(here)
    assert len(split['encoder'].t) == 2001
    for topic in ('encoder', 'reference', 'torque_command', 'applied_torque'):
        assert np.array_equal(split[topic].t, one[topic].t), topic
        assert np.array_equal(split[topic].v, one[topic].v), topic
    # the rod rose (2.76 rad 1 s after the π step), commanded from the other host
    assert split['encoder'].v.max() > 2.5
