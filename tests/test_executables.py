"""The installed executables given bad start-up input, or stopped: one line and exit code 2
for what they cannot run with, exit code 0 when they are done; never a traceback."""

import queue
import signal
import subprocess
import threading
import time

import pytest
from rclpy.parameter import Parameter

from aeropend_bringup.scenario import executable
from aeropend_plant.nodes.plant_node import PlantNode


def _run(package, name, *args, timeout=60):
    p = subprocess.run(
        [str(executable(package, name)), '--ros-args', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return p.returncode, p.stdout + p.stderr


@pytest.mark.parametrize(
    'package, name, args, says',
    [
        ('aeropend_plant', 'plant', ['-p', 'rig.L1:=0.2'], 'unknown rig parameter(s) rig.L1'),
        (
            'aeropend_plant',
            'plant',
            ['--params-file', '/no/such/file.yaml'],
            '--params-file /no/such/file.yaml: No such file or directory',
        ),
        ('aeropend_control', 'hinf', ['-p', 'design:=best'], "'design' must be one of"),
        (
            'aeropend_msgs_util',
            'recorder',
            ['-p', 'bag_dir:=/proc/aeropend_bag'],
            '/proc/aeropend_bag',
        ),
        ('aeropend_control', 'graph', ['-p', 'nodes:=[plant, nope]'], "'nodes' must be"),
    ],
)
def test_bad_start_up_input_is_one_line_and_exit_code_2(ros_domain, package, name, args, says):
    code, output = _run(package, name, *args)
    assert code == 2, output
    errors = [line for line in output.splitlines() if line.startswith('[ERROR]')]
    assert len(errors) == 1 and says in errors[0], output
    assert 'Traceback' not in output


def test_a_bad_params_file_is_one_line(ros_domain, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plant: [ros__parameters\n')
    code, output = _run('aeropend_plant', 'plant', '--params-file', str(bad))
    assert code == 2 and 'not valid YAML' in output and 'Traceback' not in output, output
    assert len(output.strip().splitlines()) == 1, output


def test_the_realtime_plant_stops_at_its_duration_and_exits(ros_domain):
    code, output = _run('aeropend_plant', 'plant', '-p', 'duration:=0.3', '-p', 'rate_hz:=200.0')
    assert code == 0, output
    assert 'reached duration at t = 0.3 s' in output and 'Traceback' not in output


def _lines_until(stream, wanted: str, timeout: float) -> list[str]:
    """The lines ``stream`` gives until one holds ``wanted`` (or it closes, or ``timeout``
    passes: the lines so far); a reader thread, so that a silent process cannot hang us."""
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in stream], daemon=True).start()
    said, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            said.append(lines.get(timeout=max(deadline - time.monotonic(), 0.0)))
        except queue.Empty:
            break
        if wanted in said[-1]:
            break
    return said


def test_the_reference_says_what_it_publishes_once_it_starts(ros_domain):
    # issue 26: it printed nothing, so a by-hand user could not tell it was up. The plant
    # runs until the reference has said its first sample (not for a fixed 3 s, which a
    # loaded machine spent before the two had discovered each other).
    p = subprocess.Popen(
        [
            str(executable('aeropend_control', 'reference')),
            '--ros-args',
            '-p',
            'use_sim_time:=true',
            '-p',
            'times:=[2.0]',
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    plant = subprocess.Popen(
        [
            str(executable('aeropend_plant', 'plant')),
            '--ros-args',
            '-p',
            'duration:=120.0',
            '-p',
            'rate_hz:=100.0',
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        said = _lines_until(p.stdout, 'first reference at t = ', timeout=90)
    finally:
        plant.send_signal(signal.SIGINT)
        p.send_signal(signal.SIGINT)
        said += p.communicate(timeout=20)[0].splitlines()
        plant.wait(timeout=20)
    text = '\n'.join(said)
    assert (
        'publishing r = 0 rad, then 3.14159 rad from t = 2 s on /reference, one sample '
        'per /clock tick' in text
    ), text
    first = [line for line in said if 'first reference at t = ' in line]
    assert len(first) == 1 and first[0].rstrip().endswith(' s, r = 0 rad'), text


def test_sigint_and_sigterm_stop_a_node_at_once_with_code_0(context):
    import rclpy

    watcher = rclpy.create_node('watcher', context=context)
    for sig in (signal.SIGINT, signal.SIGTERM):
        p = subprocess.Popen(
            [
                str(executable('aeropend_control', 'reference')),
                '--ros-args',
                '-p',
                'use_sim_time:=true',
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        deadline = time.monotonic() + 30
        while 'reference' not in watcher.get_node_names():  # up and spinning
            assert time.monotonic() < deadline and p.poll() is None
            time.sleep(0.05)
        t0 = time.monotonic()
        p.send_signal(sig)
        output = p.communicate(timeout=10)[0]
        assert p.returncode == 0 and time.monotonic() - t0 < 2.0, (sig, output)
        assert 'Traceback' not in output
        deadline = time.monotonic() + 30
        while 'reference' in watcher.get_node_names():  # gone before the next one
            assert time.monotonic() < deadline
            time.sleep(0.05)
    watcher.destroy_node()


TEARDOWN_PROBE = """
import os, sys
from rclpy.node import Node
from aeropend_msgs_util.runtime.spin import run_nodes

class Probe(Node):
    exit_when_finished = finished = True  # the loop ends at once: straight to teardown

    def __init__(self):
        super().__init__('teardown_probe')

    def destroy_node(self):
        tids = os.listdir('/proc/self/task')
        print(len(tids), sorted({tuple(sorted(os.sched_getaffinity(int(t)))) for t in tids}))
        super().destroy_node()

sys.exit(run_nodes(lambda: [Probe()]))
"""


def test_the_teardown_runs_on_one_cpu(ros_domain):
    """Issue 25 (Ctrl-C never hangs): Fast DDS's participant deletion can spin for good
    on two cores (eProsima/Fast-DDS#6513; spin.share_one_cpu), so run_nodes tears down
    with every thread of the process, the middleware's included, on one CPU."""
    import ast
    import os
    import sys

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip('one CPU here: nothing to share')
    p = subprocess.run(
        [sys.executable, '-c', TEARDOWN_PROBE], capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 0, p.stderr
    threads, affinities = p.stdout.split(' ', 1)
    assert int(threads) >= 5, p.stdout  # (Fast DDS's own threads are there)
    assert len(ast.literal_eval(affinities)) == 1, p.stdout
    assert len(ast.literal_eval(affinities)[0]) == 1, p.stdout


def test_an_integer_for_a_double_parameter_is_taken_at_runtime_too(context):
    # `ros2 param set /plant torque_timeout 1` sends an integer
    plant = PlantNode(context=context)
    try:
        (result,) = plant.set_parameters([Parameter('torque_timeout', value=1)])
        assert result.successful, result.reason
        assert plant.get_parameter('torque_timeout').value == 1.0
        assert plant.held.timeout_ns == 1_000_000_000
    finally:
        plant.destroy_node()


def _mapped(pid: int, what: str) -> bool:
    try:
        with open(f'/proc/{pid}/maps') as maps:
            return what in maps.read()
    except OSError:
        return False


@pytest.mark.parametrize(
    'package, name', [('aeropend_control', 'hinf'), ('aeropend_plant', 'motor')]
)
def test_ctrl_c_while_a_node_imports_is_one_line_and_exit_0(ros_domain, package, name):
    """Issue 25: SIGINT while a node was still importing (rclpy, numpy, python-control)
    gave a KeyboardInterrupt traceback and exit -2. Each round interrupts it once rclpy's
    extension is loaded (its imports under way, its main() not yet running: the process
    has logged nothing)."""
    hit = 0
    for _ in range(3):
        p = subprocess.Popen(
            [str(executable(package, name))],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        deadline = time.monotonic() + 30
        while not _mapped(p.pid, '_rclpy_pybind11') and p.poll() is None:
            assert time.monotonic() < deadline, 'rclpy never loaded'
            time.sleep(0.002)
        p.send_signal(signal.SIGINT)
        output, _ = p.communicate(timeout=30)
        assert p.returncode == 0 and 'Traceback' not in output, output
        if 'interrupted while starting: stopped' in output:
            hit += 1
            assert len(output.strip().splitlines()) == 1, output
    assert hit, 'never interrupted during the imports: the test did not test it'
