"""Replay, open-loop re-evaluation, CSV export, and bad bags."""

import csv
import dataclasses
import math

import numpy as np
import pytest

from aeropend_bringup.bagtools.analysis import load_series
from aeropend_bringup.bagtools.export import export_csv
from aeropend_bringup.bagtools.reevaluate import OUTPUT, reevaluate
from aeropend_bringup.cli import main
from aeropend_bringup.scenario import load_scenario, run
from aeropend_control import hinf, switched
from aeropend_msgs_util.bag import BagReader
from aeropend_msgs_util.nodes.replay import replay
from aeropend_plant.motor import most_torque
from aeropend_plant.rig import load_rig


@pytest.fixture(scope='module')
def source_bag(tmp_path_factory):
    """A short closed-loop pi-step bag (in-process lockstep run) on its own domain."""
    import os

    old = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    os.environ['ROS_DOMAIN_ID'] = str(10 + (os.getpid() + 57) % 90)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    try:
        sc = dataclasses.replace(load_scenario('breganon-pi-step'), duration=1.5)
        yield run(sc, tmp_path_factory.mktemp('src'), in_process=True, log=lambda *_: None)
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _by_topic(bag):
    out = {}
    with BagReader(bag) as r:
        for m in r.messages():
            out.setdefault(m.topic, []).append(m.data)
    return out


@pytest.mark.parametrize('rate', [1.0, 10.0])
def test_replay_publishes_the_recorded_messages(tmp_path, ros_domain, source_bag, rate):
    counts = replay(source_bag, rate=rate, record=tmp_path / 'bag', log=lambda *_: None)
    original, replayed = _by_topic(source_bag), _by_topic(tmp_path / 'bag')
    assert counts['published'] == sum(len(v) for v in original.values())
    assert set(replayed) == set(original)
    for topic, data in original.items():
        # same count, same order, same bytes (so the same stamps) on every topic
        assert replayed[topic] == data, topic
    a, b = load_series(source_bag)['encoder'], load_series(tmp_path / 'bag')['encoder']
    assert np.array_equal(a.t, b.t) and np.array_equal(a.v, b.v)


def test_replay_options_select_topics_and_offset(tmp_path, ros_domain, source_bag):
    ns = '/breganon_pi_step'
    replay(
        source_bag,
        topics=[f'{ns}/encoder'],
        start_offset=1.0,
        record=tmp_path / 'bag',
        log=lambda *_: None,
    )
    rec = load_series(tmp_path / 'bag')
    assert list(rec) == ['encoder']
    # The offset is on log (receive) time, as ros2 bag play's: exactly the encoder
    # messages logged from 1 s after the bag's first message on are replayed.
    with BagReader(source_bag) as reader:
        msgs = list(reader.messages())
    t0 = msgs[0].log_time_ns + 1_000_000_000
    expected = [m.data for m in msgs if m.topic == f'{ns}/encoder' and m.log_time_ns >= t0]
    assert _by_topic(tmp_path / 'bag')[f'{ns}/encoder'] == expected
    # Log times trail the stamps by the recorder's lag, so bound the count loosely: about
    # the 501 samples stamped 1.0 s to 1.5 s.
    assert 400 < len(expected) < 600


def test_replay_into_a_slow_node_is_paced_not_lossy(tmp_path, ros_domain, source_bag):
    # A node that takes 3 ms per encoder sample answers a 1 kHz replay: unpaced, its
    # depth-100 queue would overflow within a second and drop samples (as a loaded CI
    # machine once made a re-evaluated controller do). Paced on the unanswered samples,
    # every sample is answered, in order.
    import time

    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from aeropend_msgs_util.runtime.qos import CONTROL_QOS

    ns = '/breganon_pi_step'

    class SlowEcho(Node):
        def __init__(self, context):
            super().__init__('slow_echo', context=context)
            self.pub = self.create_publisher(JointState, '/echo', CONTROL_QOS)
            self.create_subscription(JointState, f'{ns}/encoder', self.on_encoder, CONTROL_QOS)

        def on_encoder(self, msg):
            time.sleep(0.003)
            self.pub.publish(msg)

    replay(
        source_bag,
        topics=[f'{ns}/encoder'],
        record=tmp_path / 'bag',
        record_topics=['/echo'],
        extra_nodes=lambda ctx: [SlowEcho(ctx)],
        backlog=lambda rep, rec: rep.published_on[f'{ns}/encoder'] - rec.message_count,
        log=lambda *_: None,
    )
    assert _by_topic(tmp_path / 'bag')['/echo'] == _by_topic(source_bag)[f'{ns}/encoder']


def test_samples_a_node_never_answers_are_written_off_not_waited_for(
    tmp_path, ros_domain, source_bag, monkeypatch
):
    # A node that never answers every 10th encoder sample (as a controller ignores a NaN
    # position): the owed count only grows, so after a stall the replay writes those off
    # (with a warning) and goes on, instead of holding for good or crawling.
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from aeropend_msgs_util.nodes import replay as replay_module
    from aeropend_msgs_util.runtime.qos import CONTROL_QOS

    monkeypatch.setattr(replay_module._Pacer, 'STALL_S', 0.5)
    ns = '/breganon_pi_step'

    class Picky(Node):
        def __init__(self, context):
            super().__init__('picky', context=context)
            self.seen = 0
            self.pub = self.create_publisher(JointState, '/echo', CONTROL_QOS)
            self.create_subscription(JointState, f'{ns}/encoder', self.on_encoder, CONTROL_QOS)

        def on_encoder(self, msg):
            self.seen += 1
            if self.seen % 10:
                self.pub.publish(msg)

    said = []
    replay(
        source_bag,
        topics=[f'{ns}/encoder'],
        record=tmp_path / 'bag',
        record_topics=['/echo'],
        extra_nodes=lambda ctx: [Picky(ctx)],
        backlog=lambda rep, rec: rep.published_on[f'{ns}/encoder'] - rec.message_count,
        log=said.append,
    )
    encoder = _by_topic(source_bag)[f'{ns}/encoder']
    assert _by_topic(tmp_path / 'bag')['/echo'] == [m for k, m in enumerate(encoder, 1) if k % 10]
    assert any('taking them as lost' in line for line in said)


def test_start_offset_counts_from_the_bags_start_not_the_selections(tmp_path):
    # The selected topic's first message comes 0.4 s after the bag's first message (on
    # another topic); the offset and the replay timing still count from the bag's start,
    # as ros2 bag play's do. A loaded machine logs the first encoder sample a few ms late,
    # which is how counting from the selection once dropped samples in CI.
    import struct

    from aeropend_msgs_util.bag import BagWriter
    from aeropend_msgs_util.nodes.replay_node import load_messages

    def text(s):
        raw = s.encode() + b'\x00'
        return b'\x00\x01\x00\x00' + struct.pack('<I', len(raw)) + raw

    with BagWriter(tmp_path / 'bag') as w:
        w.add_topic('/a', 'std_msgs/msg/String')
        w.add_topic('/b', 'std_msgs/msg/String')
        w.write('/a', text('a0'), 10_000_000_000)
        for k in range(10):
            w.write('/b', text(f'b{k}'), 10_400_000_000 + k * 100_000_000)
    with BagReader(tmp_path / 'bag') as r:
        assert r.start_time_ns() == 10_000_000_000
    types, _, messages, t0 = load_messages(str(tmp_path / 'bag'), ['/b'], 0.5)
    assert list(types) == ['/b'] and t0 == 10_500_000_000
    assert [m[2] for m in messages] == [text(f'b{k}') for k in range(1, 10)]
    assert [m[0] for m in messages] == [k * 100_000_000 for k in range(9)]
    _, _, messages, t0 = load_messages(str(tmp_path / 'bag'), ['/b'], 0.0)
    assert t0 == 10_000_000_000 and messages[0][0] == 400_000_000


def test_a_bag_whose_log_times_went_back_is_replayed_with_a_warning(tmp_path):
    """Issue 25 item 10 (a real plant-restart bag, benchmarks/restart_bags.py): a sim-time
    recorder logs a restarted plant's run from 0 again; a replay by log time (as ros2 bag
    play) interleaves the runs, which is said once, never silently."""
    import struct

    from aeropend_msgs_util.bag import BagWriter
    from aeropend_msgs_util.nodes.replay_node import load_messages

    def text(s):
        raw = s.encode() + b'\x00'
        return b'\x00\x01\x00\x00' + struct.pack('<I', len(raw)) + raw

    def bag(name, stamps):
        with BagWriter(tmp_path / name) as w:
            w.add_topic('/a', 'std_msgs/msg/String')
            for k, ns in enumerate(stamps):
                w.write('/a', text(f'a{k}'), ns)
        said = []
        _, _, messages, _ = load_messages(str(tmp_path / name), [], 0.0, warn=said.append)
        return said, [m[0] for m in messages]

    ms = 1_000_000
    # one run, arrivals a few ms out of log-time order (jitter): no warning, sorted
    said, times = bag('one', [10 * ms, 30 * ms, 20 * ms, 40 * ms])
    assert said == [] and times == [0, 10 * ms, 20 * ms, 30 * ms]
    # a run to 3 s, then the restarted plant's from 0 (twice): said, with the count
    said, times = bag(
        'restarts',
        [
            *range(0, 3000 * ms, 100 * ms),
            *range(0, 2000 * ms, 100 * ms),
            *range(0, 1000 * ms, 100 * ms),
        ],
    )
    assert len(said) == 1 and 'go back 2 time(s)' in said[0] and 'interleave' in said[0]
    assert times == sorted(times) and len(times) == 60


def test_reevaluation_matches_the_controllers_run_offline(tmp_path, ros_domain, source_bag):
    rig = load_rig('breganon2021')
    src = load_series(source_bag)
    theta, r = src['encoder'].v, src['reference'].v

    # The same controller that ran the loop reproduces its recorded commands exactly.
    out = reevaluate(source_bag, 'hinf', tmp_path / 'hinf', log=lambda *_: None)
    with BagReader(out) as reader:
        assert reader.metadata['custom_data']['open_loop'] == 'true'
        assert list(reader.topics()) == [f'/breganon_pi_step/{OUTPUT}']
    again = load_series(out, namespace='/breganon_pi_step')[OUTPUT]
    assert np.array_equal(again.t, src['encoder'].t)
    assert np.max(np.abs(again.v - src['torque_command'].v)) < 1e-12

    # The other controller on the same samples equals it run offline on them.
    out = reevaluate(source_bag, 'switched', tmp_path / 'switched', log=lambda *_: None)
    got = load_series(out, namespace='/breganon_pi_step')[OUTPUT].v
    # (within what the motors give at all, as the node bounds it: its commands on this
    # pi step, from a law linearized at pi/4, reach 3.65 N m)
    most = most_torque(rig)
    c = switched.SwitchedController(
        switched.design_for_rig(rig, theta0=math.pi / 4), dt=1e-3, u_limits=(-most, most)
    )
    # Two recorded topics (one sample per /clock tick each): equal in length only if the
    # recording caught both at the same ticks, not by construction, so not strict; the
    # length check below says whether every re-evaluated command was compared.
    offline = np.array([c.step(th, None, rr)[0] for th, rr in zip(theta, r, strict=False)])
    assert len(got) == len(offline)
    assert np.max(np.abs(got - offline)) < 1e-12
    assert np.max(np.abs(got - src['torque_command'].v)) > 0.01  # it is another law
    assert hinf.published_design() is not None


def test_reevaluate_says_how_it_compares_and_metrics_reads_its_bag(
    tmp_path, ros_domain, source_bag, capfd
):
    """Issue 26: `aeropend reevaluate` printed no comparison with the original, and
    `metrics` on its output said "expected one encoder topic, found []". It now prints
    the re-evaluated commands against the recorded ones (the same controller: to
    1e-12), and `metrics` on its bag gives that comparison with a warning that the
    plant never felt them."""
    from aeropend_bringup.bagtools.reevaluate import open_loop_comparison

    assert (
        main(
            ['reevaluate', str(source_bag), '--controller', 'hinf', '--out', str(tmp_path / 're')]
        )
        == 0
    )
    said = capfd.readouterr()
    assert 'against the recorded torque_command' in said.out, said
    c = open_loop_comparison(tmp_path / 're' / 'bag')
    assert c['compared'] == c['reevaluated_commands'] == len(load_series(source_bag)['encoder'].t)
    assert c['max_abs_difference'] < 1e-12
    assert main(['metrics', str(tmp_path / 're' / 'bag')]) == 0
    said = capfd.readouterr()
    assert 'open-loop re-evaluation by hinf' in said.out and 'max |difference|' in said.out
    assert 'the plant never felt these torques' in said.err
    assert 'expected one encoder topic' not in said.out + said.err


def test_reevaluate_of_a_repaired_bag_says_so(tmp_path, ros_domain, source_bag, capfd):
    """Issue 25 item 1: every reader warns of a repaired, cut bag; reevaluate too (its
    replay node logs the reader's warning)."""
    import shutil

    from aeropend_msgs_util.bag import reindex

    cut = tmp_path / 'cut'
    shutil.copytree(source_bag, cut)
    (mcap,) = cut.glob('*.mcap')
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size * 3 // 4])
    reindex(cut)
    warning = BagReader(cut).warning
    assert 'repaired by reindex' in warning and 'ends early' in warning
    args = ['reevaluate', str(cut), '--controller', 'hinf', '--out', str(tmp_path / 're')]
    assert main(args) == 0
    assert warning in capfd.readouterr().err


def test_export_writes_one_csv_per_topic(tmp_path, source_bag):
    paths = export_csv(source_bag, tmp_path / 'csv')
    # encoder, reference, torque_command, applied_torque, motor_voltages, markers, clock,
    # diagnostics
    assert len(paths) == 8
    enc = next(p for p in paths if p.name.endswith('encoder.csv'))
    with open(enc) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1501
    assert set(rows[0]) >= {
        'log_time_ns',
        'header.stamp.sec',
        'header.stamp.nanosec',
        'name.0',
        'position.0',
    }
    series = load_series(source_bag)['encoder']
    assert float(rows[-1]['position.0']) == series.v[-1]


def _bad_bag(folder, case):
    folder.mkdir(parents=True)
    if case == 'missing':
        return folder / 'nope'
    if case == 'not mcap':
        text = folder / 'text.mcap'
        text.write_text('not a bag\n')
        return text
    assert case == 'empty dir', case
    return folder


def _argv(command, bag, tmp_path):
    return {
        'replay': ['replay', str(bag)],
        'metrics': ['metrics', str(bag)],
        'export': ['export', str(bag), '--csv', str(tmp_path / 'csv')],
    }[command]


@pytest.mark.parametrize('case', ['missing', 'not mcap', 'empty dir'])
@pytest.mark.parametrize('command', ['replay', 'metrics', 'export'])
def test_bad_bags_are_clear_errors(tmp_path, ros_domain, capsys, case, command):
    bag = _bad_bag(tmp_path / 'bad', case)
    assert main(_argv(command, bag, tmp_path)) == 2
    err = capsys.readouterr().err
    assert err.startswith('aeropend: error:') and 'Traceback' not in err
    assert len(err.splitlines()) == 1
    assert str(bag) in err or bag.name in err  # names the file


@pytest.mark.parametrize('command', ['replay', 'metrics', 'export'])
def test_a_truncated_bag_is_read_with_one_warning(
    tmp_path, ros_domain, source_bag, capfd, command
):
    """Cut inside a chunk as a killed recorder leaves it: read from its complete chunks
    (the run rewritten in 64 KiB chunks, cut at 80 %: past the step at 1 s), and said so
    once on stderr (replay's warning comes through the ROS logger)."""
    from aeropend_msgs_util.bag import BagWriter

    bag = tmp_path / 'chunked'
    with BagReader(source_bag) as reader, BagWriter(bag, chunk_size=65536) as writer:
        for topic, type_name in reader.topics().items():
            writer.add_topic(topic, type_name)
        for m in reader.messages():
            writer.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
    mcap = bag / 'chunked_0.mcap'
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size * 4 // 5])
    reader = BagReader(bag)
    warning = reader.warning
    assert 'unfinished bag' in warning and 'skipped a truncated chunk' in warning
    # (80 % of the file's bytes, which end with its summary and hold the markers' larger
    # messages besides the samples: 81 % of the encoder samples here, within 70 to 90 %)
    assert 0.7 * 1501 < reader.message_counts()['/breganon_pi_step/encoder'] < 0.9 * 1501
    assert main(_argv(command, bag, tmp_path)) == 0
    err = capfd.readouterr().err
    assert [line for line in err.splitlines() if 'unfinished bag' in line] == [
        line for line in err.splitlines() if warning in line
    ]
    assert sum(warning in line for line in err.splitlines()) == 1


def test_replay_of_a_bag_without_the_topic_names_it(tmp_path, ros_domain, source_bag):
    with pytest.raises(ValueError, match='/no/such/topic'):
        replay(source_bag, topics=['/no/such/topic'], log=lambda *_: None)


@pytest.mark.parametrize(
    'setting, said',
    [
        ('nosuch=1', 'nosuch: no such parameter of the hinf node'),
        ('garbage', 'garbage: not NAME=VALUE'),
        ('=1', 'not NAME=VALUE'),
        ('rate_hz=-5', 'rate_hz'),
    ],
)
def test_reevaluate_refuses_a_setting_it_cannot_make_in_one_line(
    tmp_path, ros_domain, source_bag, capfd, setting, said
):
    """Issue 25: `--set nosuch=1` and `--set garbage` were ignored (exit 0, the output
    looking like a re-evaluation with the change); they fail as `rate_hz=-5` does."""
    args = ['reevaluate', str(source_bag), '--controller', 'hinf', '--out', str(tmp_path)]
    assert main(args + ['--set', setting]) == 2
    err = capfd.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith('aeropend: error:')]
    assert len(errors) == 1 and said in errors[0] and 'Traceback' not in err, err
    assert not (tmp_path / 'bag').exists()  # refused before anything ran
