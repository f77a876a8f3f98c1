"""Issue 25 item 7: starting a scenario that is already running (into the same output
folder, or into the same namespace on the same ROS domain) stopped the earlier run, and
the newcomer won. The run that was there first wins; the newcomer refuses in one line."""

import os
import subprocess
import sys
import textwrap

import pytest
import rclpy

from aeropend_bringup.cli import main

HOLDER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from aeropend_bringup.scenario.claims import claim_run
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    claims = claim_run('breganon-pi-step', '/breganon_pi_step', int(sys.argv[2]), out)
    (out / 'bag').mkdir(exist_ok=True)
    (out / 'bag' / 'first_run.mcap').write_text('the first run is writing this')
    print('claimed', flush=True)
    sys.stdin.read()
    """
)


@pytest.fixture
def first_run(tmp_path):
    """A run that claimed tmp_path/first on domain 97 and is writing its bag."""
    proc = subprocess.Popen(
        [sys.executable, '-c', HOLDER, str(tmp_path / 'first'), '97'],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline() == 'claimed\n'
        yield tmp_path / 'first'
    finally:
        proc.kill()
        proc.wait()


def test_a_second_start_of_a_running_scenario_refuses_and_the_first_goes_on(
    first_run, tmp_path, capsys, monkeypatch
):
    def no_ros(*args, **kwargs):
        raise AssertionError('the newcomer started a ROS graph')

    monkeypatch.setattr(rclpy, 'init', no_ros)
    monkeypatch.setenv('ROS_DOMAIN_ID', '97')
    for out, what in (
        (first_run, f'the output folder {first_run}'),
        (tmp_path / 'other', 'namespace /breganon_pi_step on ROS_DOMAIN_ID=97'),
    ):
        assert main(['scenario', 'breganon-pi-step', '--out', str(out)]) == 2
        out_text, err = capsys.readouterr()
        (line,) = err.splitlines()
        assert line.startswith(
            f'aeropend: error: breganon-pi-step: not started: {what} is in use by the run '
            'of breganon-pi-step started at '
        ), line
        assert line.endswith(
            'that run goes on; wait for it to end, or choose another --out / ROS_DOMAIN_ID'
        ), line
    # the first run's bag is untouched
    assert (first_run / 'bag' / 'first_run.mcap').read_text() == 'the first run is writing this'


def test_a_claim_ends_with_its_process(tmp_path):
    """Killed (SIGKILL), a run frees its claims: the next run may start."""
    from aeropend_bringup.scenario.claims import claim_run

    proc = subprocess.Popen(
        [sys.executable, '-c', HOLDER, str(tmp_path / 'out'), '96'],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline() == 'claimed\n'
    os.kill(proc.pid, 9)
    proc.wait()
    claims = claim_run('breganon-pi-step', '/breganon_pi_step', 96, tmp_path / 'out')
    claims.release()
