"""Reading bags for analysis (fast CDR path against the generic decoder) and the warnings
of bag_metrics."""

import math
import struct

import numpy as np
import pytest

from aeropend_bringup.bagtools.analysis import SERIES, bag_metrics, load_series
from aeropend_msgs_util import cdr
from aeropend_msgs_util.bag import BagReader, BagWriter

from synthetic import JOINT_STATE, NS, rclpy_joint_state, restart_bag, step_bag


def generic_series(bag):
    """The series as mcap_ros2's dynamic decoder reads them, message by message (what
    load_series did before the fast path): the oracle."""
    reader = BagReader(bag)
    raw = {}
    for topic, log_ns, msg in reader.decoded([t for t in reader.topics() if t != '/clock']):
        short = topic[len(NS) + 1 :]
        field, width = SERIES[short.rsplit('/', 1)[-1]]
        t, v = raw.setdefault(short, ([], []))
        if width == 0:
            t.append(log_ns * 1e-9)
            v.append(getattr(msg, field))
            continue
        values = list(getattr(msg, field))
        if len(values) >= width:
            t.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            v.append(values[:width] if width > 1 else values[0])
    out = {}
    for short, (t, v) in raw.items():
        t = np.asarray(t, dtype=float)
        v = np.asarray(v, dtype=object if v and isinstance(v[0], str) else float)
        order = np.argsort(t, kind='stable')
        out[short] = (t[order], v[order])
    return out


def graph_bag(path, n=600):
    """Every kind of topic the graph records, with rclpy's padded bytes on some topics,
    messages without values, several joints, an odd frame id, out-of-order log times."""
    rng = np.random.default_rng(11)
    with BagWriter(path) as bag:
        for topic in (
            'encoder',
            'reference',
            'torque_command',
            'applied_torque',
            'motor_voltages',
            'hinf/torque_command',
        ):
            bag.add_topic(f'{NS}/{topic}', JOINT_STATE)
        bag.add_topic(f'{NS}/switching_index', 'std_msgs/msg/Int32')
        bag.add_topic(f'{NS}/active_controller', 'std_msgs/msg/String')
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for k in range(n):
            stamp = divmod(k * 1_000_000 + 7, 1_000_000_000)
            log = k * 1_000_000 + (500_000 if k % 50 == 3 else 0)  # a late receive now and then
            encode = rclpy_joint_state if k % 4 == 0 else cdr.encode_joint_state
            bag.write(
                f'{NS}/encoder', encode(*stamp, name=['pivot'], position=[rng.normal()]), log
            )
            bag.write(
                f'{NS}/reference',
                encode(*stamp, name=['pivot'], frame_id='odd', position=[float(k > 100)]),
                log,
            )
            effort = [] if k % 97 == 5 else [rng.normal()]  # commands with no value
            bag.write(f'{NS}/torque_command', encode(*stamp, name=['pivot'], effort=effort), log)
            bag.write(f'{NS}/hinf/torque_command', encode(*stamp, effort=effort), log)
            bag.write(
                f'{NS}/applied_torque', encode(*stamp, name=['pivot'], effort=[rng.normal()]), log
            )
            bag.write(
                f'{NS}/motor_voltages',
                encode(
                    *stamp, name=['left_motor', 'right_motor'], effort=list(rng.normal(size=2))
                ),
                log,
            )
            bag.write(f'{NS}/switching_index', cdr.encode_int32(int(rng.integers(1, 9))), log)
            bag.write('/clock', b'\x00\x01\x00\x00' + struct.pack('<iI', *stamp), log)
            if k in (0, 250, 251):
                bag.write(
                    f'{NS}/active_controller',
                    cdr.encode_string('hinf' if k != 250 else 'switched'),
                    log,
                )
    return path


def assert_same_series(got, want):
    assert sorted(got) == sorted(want)
    for short, (t, v) in want.items():
        assert got[short].t.tobytes() == t.tobytes(), short
        if v.dtype == object:
            assert list(got[short].v) == list(v), short
        else:
            assert got[short].v.shape == v.shape and got[short].v.tobytes() == v.tobytes(), short


def test_fast_series_equal_the_generic_decoder_bit_for_bit(tmp_path):
    bag = graph_bag(tmp_path / 'bag')
    series = load_series(bag)
    assert_same_series(series, generic_series(bag))
    assert len(series['torque_command'].t) == 600 - sum(k % 97 == 5 for k in range(600))
    assert series['motor_voltages'].v.shape == (600, 2)
    assert list(series['active_controller'].v) == ['hinf', 'switched', 'hinf']


def test_other_types_and_big_endian_cdr_go_to_the_generic_decoder(tmp_path):
    """switching_index as std_msgs/Int64 (no fast decoder) and an encoder published in
    big-endian CDR (the fast decoder refuses it) still give the right series."""

    def big_endian_joint_state(sec, nanosec, position):
        body = struct.pack('>iI', sec, nanosec) + struct.pack('>I', 1) + b'\x00'  # frame_id ''
        body += b'\x00' * 3 + struct.pack('>I', 1) + struct.pack('>I', 6) + b'pivot\x00'
        body += b'\x00' * 2 + struct.pack('>I', 1) + b'\x00' * 4 + struct.pack('>d', position)
        body += struct.pack('>II', 0, 0)
        return b'\x00\x00\x00\x00' + body

    path = tmp_path / 'bag'
    with BagWriter(path) as bag:
        bag.add_topic(f'{NS}/encoder', JOINT_STATE)
        bag.add_topic(f'{NS}/switching_index', 'std_msgs/msg/Int64')
        for k in range(20):
            bag.write(f'{NS}/encoder', big_endian_joint_state(0, k * 1000, k / 8), k * 1000)
            bag.write(
                f'{NS}/switching_index',
                b'\x00\x01\x00\x00' + struct.pack('<q', 2**40 + k),
                k * 1000,
            )
    with pytest.raises(cdr.CdrError):
        cdr.decode_joint_state(big_endian_joint_state(0, 0, 1.0))
    series = load_series(path)
    assert series['encoder'].v.tolist() == [k / 8 for k in range(20)]
    assert series['encoder'].t.tolist() == [k * 1000 * 1e-9 for k in range(20)]
    assert series['switching_index'].v.tolist() == [float(2**40 + k) for k in range(20)]


# ---------------------------------------------------------------------------------------
# bag_metrics warnings
# ---------------------------------------------------------------------------------------


def test_a_clean_run_has_no_warnings(tmp_path):
    m = bag_metrics(step_bag(tmp_path / 'bag'))
    assert m['warnings'] == []
    assert m['step']['rise_time'] == pytest.approx(0.2 * math.log(9), abs=2e-3)


def test_a_loop_that_never_moved_is_warned_about(tmp_path):
    m = bag_metrics(step_bag(tmp_path / 'zero', torque='zero'))
    assert m['step']['overshoot_percent'] == 0.0  # what the numbers alone say
    assert m['warnings'] == [
        'applied_torque: all 3001 torques are exactly 0 while the '
        'reference changes: the loop never moved'
    ]
    m = bag_metrics(step_bag(tmp_path / 'none', torque=None))
    assert m['warnings'] == [
        'no torque_command or applied_torque messages: the loop never '
        'drove the rod (these metrics are of an unpowered run)'
    ]


def test_empty_topics_missing_samples_and_lost_messages_are_warned_about(tmp_path):
    missing = list(range(1500, 1510)) + [2000]
    m = bag_metrics(
        step_bag(
            tmp_path / 'bag',
            missing=missing,
            empty_topics=['motor_voltages'],
            lost={'encoder': 11, 'reference': 2},
        )
    )
    assert m['samples']['encoder'] == 3001 - 11
    assert m['warnings'] == [
        f'{NS}/motor_voltages: no messages (the topic was recorded but is empty)',
        'encoder: 11 samples missing in 2 gaps (spacings over 1.5 x the median period of '
        '1 ms); largest gap 11 ms, ending at t = 1.5100 s',
        f'the recorder lost 13 messages: {NS}/encoder 11, {NS}/reference 2',
    ]


def test_an_unfinished_bag_is_measured_with_its_warning(tmp_path):
    bag = step_bag(tmp_path / 'bag', unfinished=True)
    reader = BagReader(bag)
    assert reader.unfinished
    m = bag_metrics(bag)
    assert m['warnings'] == [reader.warning]
    assert m['samples']['encoder'] == 3001


def swap_bag(path, theta_before: float, forwarded_after: bool = True, n=4000):
    """hinf drives to r = 1 rad, switched takes over at t = 2 s: the rod at
    ``theta_before`` until then, at r after; ``forwarded_after`` False: the selector
    forwarded nothing after the switch (it refused every command: the motors were off)."""
    with BagWriter(path) as bag:
        for topic in (
            'encoder',
            'reference',
            'torque_command',
            'applied_torque',
            'hinf/torque_command',
            'switched/torque_command',
        ):
            bag.add_topic(f'{NS}/{topic}', JOINT_STATE)
        for k in range(n):
            stamp, log = divmod(k * 1_000_000, 1_000_000_000), k * 1_000_000
            up = k >= 2000
            theta = 1.0 if up else theta_before
            hinf, switched = 0.1, 0.1 + (0.004 if up else 0.005)
            tau = switched if up else hinf
            for topic, kw in (
                ('encoder', {'position': [theta]}),
                ('reference', {'position': [1.0]}),
                ('hinf/torque_command', {'effort': [hinf]}),
                ('switched/torque_command', {'effort': [switched]}),
                ('applied_torque', {'effort': [tau if forwarded_after or not up else 0.0]}),
            ):
                bag.write(
                    f'{NS}/{topic}', cdr.encode_joint_state(*stamp, name=['pivot'], **kw), log
                )
            if forwarded_after or not up:
                bag.write(
                    f'{NS}/torque_command',
                    cdr.encode_joint_state(*stamp, name=['pivot'], effort=[tau]),
                    log,
                )
    return path


@pytest.mark.parametrize('case', ['settled', 'rod not up', 'motors off after'])
def test_a_swap_jump_is_said_to_mean_nothing_when_the_loop_was_not_settled(tmp_path, case):
    """Issue 26: a realtime swap reported a 0.064 N m jump with the rod 2.01 rad off
    before it, and the motors off after it. The jump is still measured, and a warning
    says why it tells nothing of bumpless transfer."""
    bag = swap_bag(
        tmp_path / 'bag',
        theta_before=1.0 if case != 'rod not up' else -1.01,
        forwarded_after=case != 'motors off after',
    )
    m = bag_metrics(bag, {'kind': 'swap', 'switch_times': [2.0]})
    (sw,) = m['switches']
    assert sw['t'] == 2.0
    swap_lines = [w for w in m['warnings'] if w.startswith('switch at t = 2 s')]
    if case == 'settled':
        assert sw['torque_jump'] == pytest.approx(0.004) and not swap_lines
        assert sw['settled_before'] and sw['forwarded_after'] == 1.0
    elif case == 'rod not up':
        assert not sw['settled_before']
        assert (
            len(swap_lines) == 1 and 'not settled' in swap_lines[0] and '2.01 rad' in swap_lines[0]
        ), m['warnings']
    else:
        assert sw['forwarded_after'] == 0.0
        assert len(swap_lines) == 1 and 'the motors were off' in swap_lines[0], m['warnings']


@pytest.mark.parametrize('stray', [math.nan, math.inf, 0.37])
def test_a_stray_sample_is_left_out_and_said(tmp_path, stray):
    """Issue 26: a bag with a stray NaN sample (the recorder records every writer) stopped
    `aeropend metrics` with 'y contains NaN'. The sample is left out, said in one
    warning, and the metrics are those of the bag without it."""
    clean = bag_metrics(step_bag(tmp_path / 'clean'))
    m = bag_metrics(step_bag(tmp_path / 'stray', strays={1500: stray}))
    left = [w for w in m['warnings'] if w.startswith('encoder: 1 sample(s)')]
    assert len(left) == 1, m['warnings']
    assert ('not finite' in left[0]) == (not math.isfinite(stray))
    assert m['step'] == clean['step'] and m['samples'] == clean['samples']


def test_a_bag_across_a_plant_restart_is_measured_on_its_last_timeline(tmp_path):
    """Issue 26: `plot` on a bag recorded across a plant restart overlaid both timelines
    (and `metrics` stopped: 't must be strictly increasing'). The last run is measured and
    drawn alone, and a warning says what was left out."""
    from aeropend_bringup.bagtools.analysis import plot_bag

    bag = step_bag(tmp_path / 'restart', n=2000, second_run=3001)
    series = load_series(bag)
    assert len(series['encoder'].t) == 3001 and np.all(np.diff(series['encoder'].t) > 0)
    (line,) = series.left_out
    assert 'the bag holds 2 timelines' in line and 't = 0..1.999 s (2000' in line, line
    m = bag_metrics(bag)
    slow = bag_metrics(step_bag(tmp_path / 'slow', n=3001, second_run=0))  # (tau 0.2)
    assert line in m['warnings']
    # the second run's step (tau = 0.4 s): 10-90 % rise 0.4 ln 9 = 0.879 s
    assert m['step']['rise_time'] == pytest.approx(0.4 * math.log(9), abs=2e-3)
    assert slow['step']['rise_time'] == pytest.approx(0.2 * math.log(9), abs=2e-3)
    said = []
    plot_bag(bag, tmp_path / 'figure.png', warn=said.append)
    assert said == [line] and (tmp_path / 'figure.png').stat().st_size > 0


def test_a_real_plant_restart_is_measured_on_the_new_run_alone(tmp_path):
    """The shape a SIGKILLed plant restarted by hand leaves in a realtime bag
    (``benchmarks/restart_bags.py``; ``synthetic.restart_bag``): the new timeline starts
    at 0 again, but its first encoder sample recorded is a later one (Fast DDS matched
    the new plant late: 2.452 s in one bag, 0.73 and 0.854 s in others); the nodes that
    lived on come first, stamped before it; the old controller's and motor's answers to
    the old plant's last tick come after its last encoder sample. The last timeline is
    what reached the recorder after the restart, and nothing of the old run is in it:
    an old answer (5 N m here), stamped inside the new run's span when the new run is
    the longer one, was drawn and exported as the new run's."""
    series = load_series(restart_bag(tmp_path / 'bag', old_end_ms=800, new_end_ms=1000))
    assert series.timelines == 2
    assert series.timeline_spans == [
        '1: t = 0.5..0.8 s (301 encoder samples)',
        '2: t = 0.2..1 s (801 encoder samples)',
    ]
    enc = series['encoder']
    assert len(enc.t) == 801 and enc.t[0] == pytest.approx(0.2) and enc.t[-1] == 1.0
    for name in ('torque_command', 'applied_torque'):
        u = series[name]
        assert np.max(np.abs(u.v)) == pytest.approx(0.5), f'{name}: an old answer taken'
        # the new run's own from just before its first encoder sample (20 periods) on
        assert u.t[0] >= 0.2 - 0.02 - 1e-9 and len(u.t) == len(np.unique(u.t))
    m = bag_metrics(restart_bag(tmp_path / 'short', old_end_ms=800, new_end_ms=600))
    assert m['samples']['encoder'] == 401 and m['t_end'] == pytest.approx(0.6)


def test_a_controller_or_motor_restarted_mid_run_is_said(tmp_path):
    """By hand, hinf SIGKILLed and started again left 2.5 s without torque_command, the
    motor 1.4 s without applied_torque (benchmarks/restart_bags.py); the plant's
    timeline goes on, and `metrics` measured the step with no warning (`--strict` 0).
    A gap under COMMAND_GAP_S (a loaded machine's stall) is not one."""
    from aeropend_bringup.bagtools.analysis import COMMAND_GAP_S

    m = bag_metrics(step_bag(tmp_path / 'killed', torque_gap=(1500, 2900)))
    lines = [w for w in m['warnings'] if 'gap(s) over' in w]
    assert lines == [
        f'{name}: 1 gap(s) over {COMMAND_GAP_S:g} s while the encoder went on, the '
        f'longest 1.401 s after t = 1.4990 s (the {who} stopped or was restarted: these '
        f'metrics include its absence)'
        for name, who in (('torque_command', 'controller'), ('applied_torque', 'motor'))
    ], m['warnings']
    short = bag_metrics(step_bag(tmp_path / 'stall', torque_gap=(1500, 1900)))
    assert not [w for w in short['warnings'] if 'gap(s) over' in w], short['warnings']
