"""The installed executables as separate processes, as `ros2 run` starts them."""

import dataclasses

import numpy as np
import pytest

from aeropend_bringup.bagtools.analysis import load_series
from aeropend_bringup.scenario import executable, load_scenario, run


def test_separate_processes_leave_a_complete_bag_equal_to_the_in_process_run(tmp_path, ros_domain):
    sc = dataclasses.replace(load_scenario('breganon-pi-step'), duration=1.3)
    bag = run(sc, tmp_path / 'procs', in_process=False, log=lambda *_: None)
    # The runner started the colcon-installed executables, one per node.
    for package, exe in (
        ('aeropend_plant', 'plant'),
        ('aeropend_plant', 'motor'),
        ('aeropend_control', 'hinf'),
        ('aeropend_control', 'reference'),
        ('aeropend_plant', 'viz'),
        ('aeropend_msgs_util', 'recorder'),
    ):
        assert executable(package, exe).parts[-3:] == ('lib', package, exe)
    assert (bag / 'metadata.yaml').is_file()

    # An independent reader sees every topic with its type and every sample.
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
    ns = sc.namespace
    expected = {
        f'{ns}/{t}': 1301
        for t in (
            'encoder',
            'reference',
            'torque_command',
            'applied_torque',
            'motor_voltages',
            'clock',
        )
    }
    # the viz node's markers: one array per 20 ms of sim time, 0 to 1.3 s
    expected[f'{ns}/markers'] = 66
    # the run's /clock lives in its namespace; every node reports on diagnostics (1 Hz)
    assert counts.pop(f'{ns}/diagnostics') > 0
    assert counts == expected
    assert types[f'{ns}/markers'] == 'visualization_msgs/msg/MarkerArray'
    assert types[f'{ns}/clock'] == 'rosgraph_msgs/msg/Clock'
    assert types[f'{ns}/diagnostics'] == 'diagnostic_msgs/msg/DiagnosticArray'
    assert all(
        types[t] == 'sensor_msgs/msg/JointState'
        for t in expected
        if not t.endswith(('clock', 'markers'))
    )

    # Lockstep makes the process layout irrelevant: same encoder series, bit for bit.
    ref = run(sc, tmp_path / 'inproc', in_process=True, log=lambda *_: None)
    a, b = load_series(bag)['encoder'], load_series(ref)['encoder']
    assert np.array_equal(a.t, b.t) and np.array_equal(a.v, b.v)


def test_a_dead_node_is_reported_not_waited_for(tmp_path, ros_domain):
    sc = dataclasses.replace(
        load_scenario('breganon-pi-step'),
        duration=1.0,
        nodes={**load_scenario('breganon-pi-step').nodes, 'hinf': {'design': 'no-such-design'}},
    )
    with pytest.raises(RuntimeError, match='hinf exited'):
        run(sc, tmp_path, in_process=False, log=lambda *_: None)
