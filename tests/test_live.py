"""The live bridge: a scenario served over the Foxglove WebSocket protocol to a client that
speaks it, as Foxglove does when it connects to a ROS robot."""

import dataclasses
import os
import re
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest
import yaml
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from aeropend_bringup.bagtools.analysis import load_series
from aeropend_bringup.scenario import Live, executable, load_scenario, run, scenario_files
from aeropend_msgs_util.bag import BagReader, message_definition
from aeropend_msgs_util.cdr import decode_joint_state

from foxglove_client import Client

SHOWN = ('encoder', 'torque_command', 'motor_voltages', 'markers')
TYPES = {
    'encoder': 'sensor_msgs/msg/JointState',
    'torque_command': 'sensor_msgs/msg/JointState',
    'motor_voltages': 'sensor_msgs/msg/JointState',
    'markers': 'visualization_msgs/msg/MarkerArray',
}


def _short_pi_step(tmp_path, duration=2.0):
    doc = yaml.safe_load(scenario_files()['breganon-pi-step'].read_text())
    doc['duration'] = duration
    path = tmp_path / 'pi-step-short.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def _stop(proc):
    """A runner that did not finish: SIGINT (it stops its graph), then its whole group."""
    proc.send_signal(signal.SIGINT)
    try:
        return proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.communicate()


def _bag_by_stamp(bag, topic):
    """{stamp: raw CDR} of a bag's topic."""
    return {_stamp(m.data): m.data for m in BagReader(bag).messages([topic])}


def _stamp(data):
    fields = decode_joint_state(data)
    return fields.sec * 10**9 + fields.nanosec


def test_a_scenario_is_served_to_a_foxglove_client_as_recorded(tmp_path, ros_domain):
    """`aeropend scenario --live`, the graph as separate processes: a client gets every
    channel with its ros2msg schema, and the samples it decodes are the bag's."""
    scenario = _short_pi_step(tmp_path)
    aeropend = [sys.executable, '-m', 'aeropend_bringup.cli']
    proc = subprocess.Popen(
        [
            *aeropend,
            'scenario',
            str(scenario),
            '--out',
            str(tmp_path / 'run'),
            '--live',
            '--port',
            '0',
            '--wait-for-client',
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )  # (its graph is stopped with it)
    url = None
    for line in proc.stdout:  # the runner says where it serves before the loop starts
        m = re.search(r'live: (ws://\S+)', line)
        if m:
            url = m.group(1)
            break
    assert url is not None, proc.stderr.read()
    ns = load_scenario(str(scenario)).namespace
    client = Client(url, topics=[f'{ns}/{t}' for t in SHOWN])
    try:
        subscribed = client.wait(lambda s: f'{ns}/encoder' in s.subscribed, timeout=120)
        out, err = proc.communicate(timeout=240 if subscribed else 1)
    except subprocess.TimeoutExpired:
        out, err = _stop(proc)
    finally:
        if proc.poll() is None:
            _stop(proc)
    assert subscribed, (client.session, err[-3000:])
    assert proc.returncode == 0, err[-2000:]
    assert client.wait(lambda s: s.closed_by_server, timeout=30)
    session = client.close()

    # The SDK's name for the foxglove.websocket.v1 protocol (foxglove_bridge 3.x's too)
    assert session.subprotocol == 'foxglove.sdk.v1'
    assert session.server_info['supportedEncodings'] == ['cdr']
    assert 'time' in session.server_info['capabilities']  # sim time, from the run's clock
    for name in SHOWN:
        channel = session.channel(f'{ns}/{name}')
        assert channel['encoding'] == 'cdr' and channel['schemaEncoding'] == 'ros2msg'
        assert channel['schemaName'] == TYPES[name]
        assert channel['schema'] == message_definition(TYPES[name])

    bag = tmp_path / 'run' / 'bag'
    recorded = _bag_by_stamp(bag, f'{ns}/encoder')
    live = session.messages[f'{ns}/encoder']
    # the client watched from the first step (--wait-for-client), and got nearly every
    # sample (best-effort from the bridge: what it lost it counts, none here as a rule)
    assert _stamp(live[0][1]) == 0 and len(live) > 0.95 * len(recorded)
    for _, data in live:  # every sample is the one in the bag, byte for byte
        assert recorded[_stamp(data)] == data
    # the angles the client decodes are the run's (the π step reached: 2 s of it)
    angles = np.array([decode_joint_state(d).position[0] for _, d in live])
    assert angles.max() > 2.5

    # The markers decode with Foxglove's own ROS 2 decoder from the advertised schema.
    channel = session.channel(f'{ns}/markers')
    decode = DecoderFactory().decoder_for(
        'cdr',
        Schema(
            id=1, name=channel['schemaName'], encoding='ros2msg', data=channel['schema'].encode()
        ),
    )
    arrays = [decode(d) for _, d in session.messages[f'{ns}/markers']]
    assert arrays and all(len(a.markers) == 9 for a in arrays)
    encoder_stamps = {_stamp(d) for _, d in live}
    stamps = {
        a.markers[0].header.stamp.sec * 10**9 + a.markers[0].header.stamp.nanosec for a in arrays
    }
    assert stamps <= set(recorded) and len(stamps & encoder_stamps) > 50


def test_the_loop_is_the_same_with_a_client_connected(tmp_path, ros_domain):
    """Lockstep, one process: a connected, subscribed client changes nothing the loop does."""
    sc = dataclasses.replace(load_scenario('breganon-pi-step'), duration=1.5)
    clients = []

    def log(text, *_):
        m = re.search(r'live: (ws://\S+)', str(text))
        if m:
            clients.append(Client(m.group(1)))

    watched = run(
        sc, tmp_path / 'watched', in_process=True, log=log, live=Live(port=0, wait_for_client=True)
    )
    session = clients[0].close()
    plain = run(sc, tmp_path / 'plain', in_process=True, log=lambda *_: None)
    assert len(session.messages[f'{sc.namespace}/encoder']) > 100
    a, b = load_series(watched)['encoder'], load_series(plain)['encoder']
    assert len(a.t) == 1501
    assert np.array_equal(a.t, b.t) and np.array_equal(a.v, b.v)


def test_a_port_in_use_is_one_line_and_exit_code_2(ros_domain):
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        p = subprocess.run(
            [str(executable('aeropend_msgs_util', 'bridge')), '--ros-args', '-p', f'port:={port}'],
            capture_output=True,
            text=True,
            timeout=60,
        )
    output = p.stdout + p.stderr
    assert p.returncode == 2, output
    errors = [line for line in output.splitlines() if line.startswith('[ERROR]')]
    assert len(errors) == 1 and f'cannot serve on 127.0.0.1:{port}' in errors[0], output
    assert 'Traceback' not in output


@pytest.mark.parametrize(
    'args, says',
    [
        (['--port', '70000'], 'must be a port number'),
    ],
)
def test_bad_live_options_are_one_line(args, says):
    p = subprocess.run(
        [
            sys.executable,
            '-m',
            'aeropend_bringup.cli',
            'scenario',
            'breganon-pi-step',
            '--out',
            '/tmp/unused',
            '--live',
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and says in p.stderr and len(p.stderr.splitlines()) == 1


def test_replay_live_waits_for_a_client_and_serves_from_the_start(tmp_path, ros_domain):
    """`aeropend replay BAG --live --wait-for-client`: the replay starts only once a client
    has subscribed to the encoder, so the client gets the bag's first sample on."""
    sc = dataclasses.replace(load_scenario('breganon-pi-step'), duration=1.0)
    bag = run(sc, tmp_path / 'run', in_process=True, log=lambda *_: None)
    recorded = _bag_by_stamp(bag, f'{sc.namespace}/encoder')
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'aeropend_bringup.cli',
            'replay',
            str(bag),
            '--live',
            '--port',
            '0',
            '--wait-for-client',
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    url = None
    for line in proc.stdout:
        m = re.search(r'live: (ws://\S+)', line)
        if m:
            url = m.group(1)
            break
    assert url is not None, proc.stderr.read()
    try:
        # nothing is replayed before a client comes (the replay holds)
        waiting = proc.stdout.readline()
        assert 'waiting for' in waiting, waiting
        client = Client(url, topics=[f'{sc.namespace}/encoder'])
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            _stop(proc)
    assert proc.returncode == 0, err[-2000:]
    session = client.close()
    live = session.messages[f'{sc.namespace}/encoder']
    assert min(_stamp(d) for _, d in live) == min(recorded)
    assert len(live) > 0.95 * len(recorded)
