"""The aeropend command: identification, designs, metrics/plot of a bag, clear errors."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from aeropend_bringup.cli import main
from aeropend_msgs_util.bag import BagReader

from synthetic import rclpy_joint_state, restart_bag, step_bag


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
    assert d['norm'] < 1.0  # the central controller meets its gamma = 1 bound


def test_design_hinf_margins_with_a_motor_lag(capsys):
    # Issue 21: "with a 50 ms propeller lag the integral design's PM falls to about 20°" on
    # Gn/(Ts + 1) (19.58°; 29.4° without). At the top the lagged gravity cancellation
    # (hinf.lagged_plant) destabilizes it: a closed-loop pole at +0.294 1/s, which the
    # offline nonlinear loop shows (tests/test_robust.py).
    assert main(['design', 'hinf', '--json', '--design', 'integral']) == 0
    plain = json.loads(capsys.readouterr().out)
    assert 'motor_lag' not in plain and plain['phase_margin_deg'] == pytest.approx(29.4, abs=0.05)
    assert main(['design', 'hinf', '--json', '--design', 'integral', '--motor-lag', '0.05']) == 0
    d = json.loads(capsys.readouterr().out)
    assert d['motor_lag'] == 0.05
    assert d['phase_margin_deg'] == pytest.approx(19.58, abs=0.01)
    assert d['lag_at_top']['stable'] is False
    assert d['lag_at_top']['slowest_pole'] == pytest.approx(0.294, abs=5e-4)
    assert main(['design', 'hinf', '--json', '--design', 'optimal', '--motor-lag', '0.05']) == 0
    top = json.loads(capsys.readouterr().out)['lag_at_top']
    assert top['stable'] and top['phase_margin_deg'] == pytest.approx(23.07, abs=0.01)
    # The table says it for every design, and a lag beyond the rig's range is refused.
    assert main(['design', 'hinf', '--motor-lag', '0.05']) == 0
    out = capsys.readouterr().out
    assert 'integral   UNSTABLE' in out and 'theta = pi' in out
    with pytest.raises(SystemExit):
        main(['design', 'hinf', '--motor-lag', '50'])
    assert 'a propeller' in capsys.readouterr().err


def test_metrics_and_plot_of_a_bag(tmp_path, capsys):
    # rclpy's padded bytes (what a raw subscription records; rosbags rejects them)
    bag = step_bag(tmp_path / 'bag', encode=rclpy_joint_state)
    assert main(['metrics', str(bag), '--json']) == 0
    m = json.loads(capsys.readouterr().out)
    assert m['kind'] == 'step' and m['warnings'] == []
    assert m['step']['overshoot_percent'] == pytest.approx(0.0, abs=1e-9)
    assert m['step']['rise_time'] == pytest.approx(0.2 * math.log(9), abs=2e-3)
    png = tmp_path / 'f.png'
    assert main(['plot', str(bag), '--out', str(png)]) == 0
    assert png.stat().st_size > 10_000


def one_error_line(capsys_or_fd) -> str:
    """stderr of a command that failed on bad input: exactly one 'aeropend: error:' line."""
    err = capsys_or_fd.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('aeropend: error: '), err
    return lines[0]


@pytest.mark.parametrize(
    'argv', [['metrics', '/no/such/bag'], ['scenario', 'nope', '--out', '/tmp/x']]
)
def test_bad_input_is_an_error_message_not_a_traceback(argv, capsys):
    assert main(argv) == 2
    one_error_line(capsys)


# ---------------------------------------------------------------------------------------
# metrics warnings, --strict, unfinished bags, reindex
# ---------------------------------------------------------------------------------------


def test_metrics_warns_and_strict_fails_when_the_loop_never_moved(tmp_path, capsys):
    bag = step_bag(tmp_path / 'bag', torque='zero')
    warning = (
        'applied_torque: all 3001 torques are exactly 0 while the reference changes: '
        'the loop never moved'
    )
    assert main(['metrics', str(bag), '--json']) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)['warnings'] == [warning]
    assert err == f'aeropend: warning: {warning}\n'
    assert main(['metrics', str(bag), '--strict']) == 1
    assert 'overshoot' in capsys.readouterr().out
    assert main(['metrics', str(step_bag(tmp_path / 'good')), '--strict']) == 0
    assert capsys.readouterr().err == ''


def test_metrics_and_plot_say_what_they_left_out(tmp_path, capsys):
    # a stray NaN (another writer) and a plant restart: measured, drawn, and said
    for bag, says in (
        (
            step_bag(tmp_path / 'nan', strays={1500: float('nan')}),
            'encoder: 1 sample(s) not finite (nan) left out',
        ),
        (step_bag(tmp_path / 'restart', n=2000, second_run=3001), 'the bag holds 2 timelines'),
    ):
        assert main(['metrics', str(bag)]) == 0
        out, err = capsys.readouterr()
        assert 'overshoot' in out and err.startswith(f'aeropend: warning: {says}'), err
        assert main(['plot', str(bag), '--out', str(tmp_path / f'{bag.name}.png')]) == 0
        assert capsys.readouterr().err.startswith(f'aeropend: warning: {says}')


def test_every_bag_command_names_a_real_plant_restart(tmp_path, capsys):
    """Issue 25 item 10 on the shape of a real by-hand bag with a plant restart
    (``synthetic.restart_bag``): metrics and plot analyse the last timeline and say so,
    ``--strict`` fails; export said nothing and wrote each CSV by log time, the two runs
    interleaved; reevaluate fed the controller both runs interleaved (622 start-overs
    on a real bag, minutes, exit 0): it refuses in one line."""
    bag = restart_bag(tmp_path / 'bag')
    says = (
        'the bag holds 2 timelines (the stamps went back: a plant restarted, a replay '
        'looped): analysed the last, t = 0.2..1 s (801 encoder samples); left out '
        't = 0.5..0.8 s (301 encoder samples)'
    )
    assert main(['metrics', str(bag), '--json']) == 0
    out, err = capsys.readouterr()
    assert err == f'aeropend: warning: {says}\n' and json.loads(out)['samples']['encoder'] == 801
    assert main(['metrics', str(bag), '--strict']) == 1
    assert capsys.readouterr().err == f'aeropend: warning: {says}\n'
    assert main(['plot', str(bag), '--out', str(tmp_path / 'f.png')]) == 0
    assert capsys.readouterr().err == f'aeropend: warning: {says}\n'
    spans = '1: t = 0.5..0.8 s (301 encoder samples); 2: t = 0.2..1 s (801 encoder samples)'
    assert main(['export', str(bag), '--csv', str(tmp_path / 'csv')]) == 0
    err = capsys.readouterr().err
    assert err.startswith('aeropend: warning: the bag holds 2 timelines') and spans in err
    assert len(err.splitlines()) == 1
    rows = (tmp_path / 'csv' / 'x__encoder.csv').read_text().splitlines()[1:]
    stamps = [int(r.split(',')[1]) * 10**9 + int(r.split(',')[2]) for r in rows]
    back = [i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]]
    assert len(stamps) == 1102 and back == [301], 'not in the order recorded'
    code = main(['reevaluate', str(bag), '--controller', 'hinf', '--rig', 'breganon2021',
                 '--out', str(tmp_path / 're')])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith('aeropend: error: ') and 'cannot re-evaluate a bag of 2 timelines' in err
    assert spans in err and not (tmp_path / 're').exists()


def test_unfinished_bag_is_read_with_one_warning_line(tmp_path, capsys):
    bag = step_bag(tmp_path / 'bag', unfinished=True)
    warning = f'aeropend: warning: {BagReader(bag).warning}\n'
    assert 'unfinished bag (no summary: recorder killed?)' in warning
    assert main(['metrics', str(bag), '--json']) == 0
    out, err = capsys.readouterr()
    assert err == warning and json.loads(out)['samples']['encoder'] == 3001
    assert main(['export', str(bag), '--csv', str(tmp_path / 'csv')]) == 0
    out, err = capsys.readouterr()
    assert err == warning and len(out.splitlines()) == 4
    assert len((tmp_path / 'csv' / 'x__encoder.csv').read_text().splitlines()) == 3002
    assert main(['plot', str(bag), '--out', str(tmp_path / 'f.png')]) == 0
    assert capsys.readouterr().err == warning
    assert (tmp_path / 'f.png').stat().st_size > 10_000


def test_reindex_command_repairs_an_unfinished_bag(tmp_path, capsys):
    bag = step_bag(tmp_path / 'bag', unfinished=True)
    assert main(['reindex', str(bag)]) == 0
    assert capsys.readouterr().out == (
        f'{bag}: reindexed: kept 12004 messages (/x/encoder 3001, /x/reference 3001, '
        '/x/torque_command 3001, /x/applied_torque 3001); dropped nothing\n'
    )
    # issue 25 item 1: the repaired bag says so, and --strict fails on it
    assert main(['metrics', str(bag), '--strict']) == 1
    assert capsys.readouterr().err == (
        f'aeropend: warning: {bag}: repaired by reindex at {BagReader(bag).repaired()["at"]}: '
        'it holds what was flushed, up to the last complete chunk (log time 3.000 s); 0 bytes '
        'after it were dropped\n'
    )
    assert main(['reindex', str(bag)]) == 0
    assert capsys.readouterr().out == f'{bag}: already indexed, left as it is\n'
    assert main(['reindex', str(tmp_path / 'nope')]) == 2
    assert (
        one_error_line(capsys)
        == f'aeropend: error: {tmp_path / "nope"}: no such bag folder or .mcap file'
    )


def test_a_bag_cut_in_half_and_reindexed_says_so_and_fails_strict(tmp_path, capsys):
    """Issue 25 item 1: a bag of a 3 s run cut at half its size, then reindexed, passed
    `metrics --strict` as a complete run. It now says it was repaired, when, where its
    last complete chunk ends and the bytes dropped, and that it ends early; every
    reader (metrics, export, plot) warns, and --strict fails."""
    import datetime

    bag = step_bag(tmp_path / 'bag', labels={'planned_duration_s': '3.0'}, chunk_size=20_000)
    assert main(['metrics', str(bag), '--strict']) == 0  # whole: nothing to say
    assert capsys.readouterr().err == ''
    mcap = bag / 'bag_0.mcap'
    size = mcap.stat().st_size
    mcap.write_bytes(mcap.read_bytes()[: size // 2])
    assert main(['reindex', str(bag)]) == 0
    assert 'dropped a truncated chunk at the end' in capsys.readouterr().out
    reader = BagReader(bag)
    record = reader.repaired()
    end = reader.end_time_ns()
    assert record['last_complete_chunk_end_ns'] == end and 0 < end < 1.5e9
    assert 0 < record['bytes_dropped'] < size // 2
    at = datetime.datetime.fromisoformat(record['at'].replace('Z', '+00:00'))
    assert abs(datetime.datetime.now(datetime.UTC) - at).total_seconds() < 60
    said = [
        f'{bag}: repaired by reindex at {record["at"]}: it holds '
        f'what was flushed, up to the last complete chunk (log time {end / 1e9:.3f} s); '
        f'{record["bytes_dropped"]} bytes after it were dropped: a truncated chunk at the end '
        f'({record["bytes_dropped"]} bytes)',
        f'{bag}: ends early: its messages end at {end / 1e9:.3f} s of the planned 3 s '
        f'({3 - end / 1e9:.3f} s missing; more than 0.1 s short: the run or its recording '
        'was cut)',
    ]
    assert reader.warning == '; '.join(said)
    assert main(['metrics', str(bag), '--json']) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)['warnings'][0] == reader.warning
    assert main(['metrics', str(bag), '--strict']) == 1
    capsys.readouterr()
    warning = f'aeropend: warning: {reader.warning}\n'
    assert main(['export', str(bag), '--csv', str(tmp_path / 'csv')]) == 0
    assert capsys.readouterr().err == warning
    assert main(['plot', str(bag), '--out', str(tmp_path / 'f.png')]) == 0
    assert capsys.readouterr().err == warning


def test_a_scenario_bag_that_ends_early_says_so(tmp_path, capsys):
    """A bag whose messages end 1 s before its planned duration (not repaired: a run
    stopped early) warns, and --strict fails; one within 0.1 s of it does not. The
    scenario runner writes the planned duration into the recorder's labels."""
    from aeropend_bringup.scenario import load_scenario

    labels = load_scenario('breganon-pi-step').parameters('recorder', 'lockstep', Path('b'))
    assert 'planned_duration_s=10.0' in labels['custom_data']
    short = step_bag(tmp_path / 'short', labels={'planned_duration_s': '4.0'})
    assert main(['metrics', str(short), '--strict']) == 1
    assert capsys.readouterr().err == (
        f'aeropend: warning: {short}: ends early: its messages end at 3.000 s of the planned '
        '4 s (1.000 s missing; more than 0.1 s short: the run or its recording was cut)\n'
    )
    whole = step_bag(tmp_path / 'whole', labels={'planned_duration_s': '3.05'})
    assert main(['metrics', str(whole), '--strict']) == 0
    assert capsys.readouterr().err == ''
    bad = step_bag(tmp_path / 'bad', labels={'planned_duration_s': 'soon'})
    assert main(['metrics', str(bad)]) == 2
    assert one_error_line(capsys) == (
        f'aeropend: error: {bad / "metadata.yaml"}: custom_data planned_duration_s must be a '
        "number of seconds > 0, got 'soon'"
    )


def test_reindex_checks_crcs_and_metadata_of_a_finished_bag(tmp_path, capsys):
    """Issue 25 item 10: reindex called a CRC-corrupt bag, or one with a broken
    metadata.yaml, "already indexed" and exited 0. A chunk whose bytes fail its CRC is
    refused (one line, exit 2); a metadata.yaml that is not YAML, or whose counts are
    wrong, is rebuilt from the file, labelled repaired, and then reads right."""
    from mcap.reader import make_reader

    corrupt = step_bag(tmp_path / 'corrupt', chunk_size=20_000)
    mcap = corrupt / 'corrupt_0.mcap'
    with open(mcap, 'rb') as f:
        chunk = make_reader(f).get_summary().chunk_indexes[3]
    data = bytearray(mcap.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle] ^= 0x01  # one bit of one message's payload: only the CRC can tell
    mcap.write_bytes(bytes(data))
    assert main(['reindex', str(corrupt)]) == 2
    line = one_error_line(capsys)
    assert line.startswith(f'aeropend: error: {mcap}: truncated or corrupt MCAP file '), line
    assert 'CRCValidationError' in line and line.endswith(
        'not reindexed: the file is finished (it has its summary), and cutting it there '
        'would drop every good chunk after it: restore it from a copy'
    ), line
    assert mcap.read_bytes() == bytes(data)  # left as it was

    for name, damage in (
        ('not_yaml', lambda text: text.replace('topics_with_message_count:', '[: {')),
        ('counts', lambda text: text.replace('message_count: 3001', 'message_count: 17', 1)),
    ):
        bag = step_bag(tmp_path / name, labels={'planned_duration_s': '3.0'})
        meta = bag / 'metadata.yaml'
        good = BagReader(bag).message_counts()
        meta.write_text(damage(meta.read_text()))
        assert main(['reindex', str(bag)]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f'{bag}: reindexed: kept 12004 messages') and (
            'unreadable metadata.yaml' in out if name == 'not_yaml' else 'counts are wrong' in out
        ), out
        reader = BagReader(bag)
        assert reader.message_counts() == good
        assert reader.custom_data()['planned_duration_s'] == '3.0'  # kept from the file
        assert reader.repaired()['bytes_dropped'] == 0
        assert main(['reindex', str(bag)]) == 0
        assert capsys.readouterr().out == f'{bag}: already indexed, left as it is\n'


def test_replay_of_an_unfinished_bag_warns_and_replays(tmp_path, capfd, ros_domain):
    bag = step_bag(tmp_path / 'bag', n=200, unfinished=True)
    assert main(['replay', str(bag)]) == 0
    err = capfd.readouterr().err
    warnings = [line for line in err.splitlines() if 'unfinished bag' in line]
    assert len(warnings) == 1 and BagReader(bag).warning in warnings[0]


# ---------------------------------------------------------------------------------------
# Bad input: one line, exit code 2, never a traceback
# ---------------------------------------------------------------------------------------


def test_scenario_out_that_cannot_be_written_fails_before_ros_starts(
    tmp_path, capsys, monkeypatch
):
    import rclpy

    def no_ros(*args, **kwargs):
        raise AssertionError('a ROS context was initialized for an unwritable --out')

    monkeypatch.setattr(rclpy, 'init', no_ros)
    (tmp_path / 'plain_file').write_text('x')
    cases = {
        '/proc/x': 'cannot write the output folder: No such file or directory',
        str(
            tmp_path / 'plain_file' / 'out'
        ): f'cannot write the output folder: {tmp_path / "plain_file"} is a file, not a folder',
        str(tmp_path / 'plain_file'): 'cannot write the output folder: exists and is not a folder',
    }
    for out, reason in cases.items():
        assert main(['scenario', 'breganon-pi-step', '--out', out]) == 2
        assert one_error_line(capsys) == f'aeropend: error: {out}: {reason}'


@pytest.fixture
def bag_and_file(tmp_path):
    (tmp_path / 'plain_file').write_text('x')
    return step_bag(tmp_path / 'bag', n=1500), tmp_path / 'plain_file'


@pytest.mark.parametrize(
    'command, where, expected',
    [
        ('export', 'proc', '/proc/x: No such file or directory'),
        ('export', 'under_file', '{file}/csv: {file} is a file, not a folder'),
        ('export', 'file', '{file}: exists and is not a folder'),
        ('plot', 'proc', '/proc/x.png: No such file or directory'),  # matplotlib adds .png
        ('plot', 'under_file', '{file}: exists and is not a folder'),
        ('plot', 'dir', '{file}.png: Is a directory'),
    ],
)
def test_output_that_cannot_be_written_is_one_line(bag_and_file, capsys, command, where, expected):
    bag, plain_file = bag_and_file
    Path(f'{plain_file}.png').mkdir()
    out = {
        'proc': '/proc/x',
        'under_file': f'{plain_file}/csv' if command == 'export' else f'{plain_file}/f.png',
        'file': str(plain_file),
        'dir': f'{plain_file}.png',
    }[where]
    option = '--csv' if command == 'export' else '--out'
    assert main([command, str(bag), option, out]) == 2
    assert one_error_line(capsys) == 'aeropend: error: ' + expected.format(
        file=plain_file, bag=bag
    )


def test_replay_of_a_non_ros2_mcap_is_one_line(tmp_path, capsys):
    from mcap.writer import Writer

    path = tmp_path / 'json.mcap'
    with open(path, 'wb') as f:
        writer = Writer(f)
        writer.start(profile='')
        schema = writer.register_schema('Foo', 'jsonschema', b'{}')
        channel = writer.register_channel('/foo', 'json', schema)
        writer.add_message(channel, 1, b'{}', 1)
        writer.finish()
    assert main(['replay', str(path)]) == 2
    assert one_error_line(capsys) == (
        f"aeropend: error: {path}: topic /foo is not ROS 2 data (message encoding 'json', "
        "schema encoding 'jsonschema'; expected cdr messages with a ros2msg schema)"
    )


def test_metadata_that_is_not_yaml_is_one_line(tmp_path, capsys):
    bag = step_bag(tmp_path / 'bag', n=100)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information:\n  version: [9\n')
    for command in (
        ['metrics', str(bag)],
        ['export', str(bag), '--csv', str(tmp_path / 'c')],
        ['replay', str(bag)],
    ):
        assert main(command) == 2
        line = one_error_line(capsys)
        assert line.startswith(
            f'aeropend: error: {bag / "metadata.yaml"}: bag metadata is '
            'not valid YAML (line 3, column 1: '
        ), line


@pytest.mark.parametrize(
    'argv, expected',
    [
        (['sweep', '--random', '-3'], 'argument --random: -3: must be an integer >= 0'),
        (['sweep', '--duration', '0'], 'argument --duration: 0: must be a number > 0'),
        (['sweep', '--duration', '-2.5'], 'argument --duration: -2.5: must be a number > 0'),
        (['sweep', '--duration', 'nan'], 'argument --duration: nan: must be a number > 0'),
        (['sweep', '--workers', '0'], 'argument --workers: 0: must be an integer >= 1'),
        (['sweep', '--random', 'many'], 'argument --random: many: not an integer >= 0'),
        (['replay', 'bag', '--rate', '0'], 'argument --rate: 0: must be a number > 0'),
        (['replay', 'bag', '--timeout', '-1'], 'argument --timeout: -1: must be a number > 0'),
        (
            ['replay', 'bag', '--start-offset', '-1'],
            'argument --start-offset: -1: must be a number >= 0',
        ),
    ],
)
def test_bad_numbers_are_refused_before_running(argv, expected, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    line = one_error_line(capsys)  # (then the range's upper bound and its reason: issue 25)
    assert line.startswith(f'aeropend: error: {expected}'), line
    assert line.endswith(f'(see `aeropend {argv[0]} --help`)'), line


@pytest.mark.parametrize(
    'argv, says',
    [
        (['sweep', '--duration', '1e9'], 'one run longer than a day is no study'),
        (['sweep', '--random', '1000000000000'], 'refused beyond a day anyway'),
        (['sweep', '--random', '100000000'], 'days and'),  # the estimate, up front
        (['sweep', '--chunk', '0'], 'a batch holds every sample'),
        (['sweep', '--seed', '-1'], 'non-negative'),
        (['animate', 'BAG', '--out', 'x.gif', '--fps', '1e9'], 'hundredths of a second'),
        (['bench', '--duration', '0'], 'measures start-up'),
        (['replay', 'BAG', '--rate', 'inf'], 'under 1 us apart'),
        (['design', 'switched', '--theta0', 'nan'], 'one place of the rod'),
        (['design', 'hinf', '--amplitude', '1e300'], 'no setpoint'),
    ],
)
def test_absurd_numbers_are_refused_in_one_line_with_the_reason(argv, says, capsys):
    """Issue 25: these hung, printed a remote traceback, or (bench) ran the default."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's usage error
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith('aeropend: error:') and says in err, err
    assert len(err.strip().splitlines()) == 1


def test_work_beyond_a_day_or_the_memory_is_refused_with_an_estimate():
    from aeropend_bringup.limits import TooMuchWork, check_animation, check_sweep

    check_sweep(64 + 16, 20.0, 1e-3, 2000, 2)  # the README's study: minutes
    check_animation(10.0, 20.0, 4 * 320 * 320)
    with pytest.raises(TooMuchWork, match=r'about .* days and .* GiB'):
        check_sweep(64, 1e6, 1e-3, 2000, 2)
    with pytest.raises(TooMuchWork, match='360001 frames'):  # an hour's bag at 100 fps
        check_animation(3600.0, 100.0, 4 * 320 * 320)


def test_an_unreachable_dask_scheduler_is_one_line_at_once(tmp_path, capsys):
    import time

    t0 = time.monotonic()
    argv = ['sweep', '--scheduler', 'tcp://127.0.0.1:1', '--out', str(tmp_path), '--random', '0']
    assert main(argv + ['--duration', '1']) == 2
    err = capsys.readouterr().err
    assert 'cannot reach the Dask scheduler' in err and len(err.strip().splitlines()) == 1, err
    assert time.monotonic() - t0 < 25  # the client alone waited its 30 s timeout


def test_plot_into_a_folder_is_one_line_naming_the_file_to_give(tmp_path, capsys):
    """Issue 25: `plot --out DIR` quietly wrote DIR.png beside the folder."""
    bag = step_bag(tmp_path / 'bag', encode=rclpy_joint_state)
    (tmp_path / 'figs').mkdir()
    for out in (str(tmp_path / 'figs'), f'{tmp_path}/new/'):
        assert main(['plot', str(bag), '--out', out]) == 2
        assert 'is a folder: give the figure file' in one_error_line(capsys)
    assert not (tmp_path / 'figs.png').exists() and not (tmp_path / 'new.png').exists()
    assert main(['plot', str(bag), '--out', str(tmp_path / 'f')]) == 0  # a name: f.png
    assert str(tmp_path / 'f.png') in capsys.readouterr().out
