"""The aeropend command: identification, designs, metrics/plot of a bag, clear errors."""

import json
import math

import numpy as np
import pytest

from aeropend_control.cli import main
from aeropend_msgs_util.bag import BagWriter
from aeropend_msgs_util.messages import joint_state, seconds_to_ns


def test_identify_prints_the_two_readings(capsys):
    assert main(['identify']) == 0
    out = capsys.readouterr().out
    two_period = next(line for line in out.splitlines() if 'two_period' in line).split()
    as_printed = next(line for line in out.splitlines() if 'as_printed' in line).split()
    assert float(two_period[1]) == pytest.approx(0.3045, abs=5e-4)
    assert float(two_period[2]) == pytest.approx(33.257, abs=0.01)
    assert float(as_printed[1]) == pytest.approx(0.345, abs=1e-3)


def test_design_hinf_json_is_one_line_with_the_controller(capsys):
    assert main(['design', 'hinf', '--json', '--design', 'central']) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    d = json.loads(lines[0])
    assert d['gamma'] == 1.0
    A, B, C = np.array(d['A']), np.array(d['B']), np.array(d['C'])
    assert A.shape == (4, 4) and B.shape == (4, 1) and C.shape == (1, 4)
    assert d['norm'] < 1.0      # the central controller meets its gamma = 1 bound


def _synthetic_bag(path, n=3001, dt=1e-3):
    """A bag of a first-order step (tau = 0.2 s) written as the recorder would."""
    from rclpy.serialization import serialize_message
    w = BagWriter(path)
    for topic in ('/x/encoder', '/x/reference'):
        w.add_topic(topic, 'sensor_msgs/msg/JointState')
    for k in range(n):
        t = k * dt
        r = 1.0 if t >= 1.0 else 0.0
        y = 0.0 if t < 1.0 else 1.0 - math.exp(-(t - 1.0) / 0.2)
        ns = seconds_to_ns(t)
        # serialize_message pads, which rosbags rejects; our own reader takes it.
        w.write('/x/encoder', serialize_message(joint_state(ns, position=[y])), ns)
        w.write('/x/reference', serialize_message(joint_state(ns, position=[r])), ns)
    w.close()


def test_metrics_and_plot_of_a_bag(tmp_path, capsys):
    bag = tmp_path / 'bag'
    _synthetic_bag(bag)
    assert main(['metrics', str(bag), '--json']) == 0
    m = json.loads(capsys.readouterr().out)
    assert m['kind'] == 'step'
    assert m['step']['overshoot_percent'] == pytest.approx(0.0, abs=1e-9)
    assert m['step']['rise_time'] == pytest.approx(0.2 * math.log(9), abs=2e-3)
    png = tmp_path / 'f.png'
    assert main(['plot', str(bag), '--out', str(png)]) == 0
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize('argv', [['metrics', '/no/such/bag'], ['scenario', 'nope', '--out',
                                                                  '/tmp/x']])
def test_bad_input_is_an_error_message_not_a_traceback(argv, capsys):
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith('aeropend: error:') and 'Traceback' not in err
