"""Tests for aeropend_msgs_util.bag (rosbag2 MCAP writer/reader) and the Recorder node.

Run: cd /work/main && PYTHONPATH=src/aeropend_msgs_util ROS_AUTOMATIC_DISCOVERY_RANGE=OFF \
     .venv/bin/python -m pytest tests/test_bag.py -q
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from aeropend_msgs_util.bag import (
    DEFINITION_SEPARATOR,
    BagError,
    BagReader,
    BagWriter,
    message_definition,
    reindex,
)

SRC = Path(__file__).resolve().parents[1] / 'src' / 'aeropend_msgs_util'


def within(seconds: float, fn, *args):
    """Run fn in a thread; fail instead of hanging if it takes longer than ``seconds``."""
    box: dict = {}

    def run():
        try:
            box['value'] = fn(*args)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller
            box['error'] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), f'{fn.__name__} did not finish within {seconds} s'
    if 'error' in box:
        raise box['error']
    return box.get('value')


def clock_cdr(sec: int, nanosec: int) -> bytes:
    return b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nanosec)


#: offered QoS as rosbag2 v9 serializes it (rosbags wants every key)
QOS_YAML = (
    '- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n'
    '  deadline: {sec: 9223372036, nsec: 854775807}\n'
    '  lifespan: {sec: 9223372036, nsec: 854775807}\n  liveliness: automatic\n'
    '  liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}\n'
    '  avoid_ros_namespace_conventions: false\n'
)


def string_cdr(text: str) -> bytes:
    raw = text.encode() + b'\x00'
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(raw)) + raw


# ---------------------------------------------------------------------------------------
# message_definition
# ---------------------------------------------------------------------------------------


def test_message_definition_joint_state_has_each_dependency_once():
    text = message_definition('sensor_msgs/msg/JointState')
    assert text.startswith('# This is a message that holds data')
    assert 'std_msgs/Header header' in text
    sections = [line for line in text.splitlines() if line.startswith('MSG: ')]
    assert sections == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert text.count(f'\n{DEFINITION_SEPARATOR}\nMSG: std_msgs/Header\n') == 1
    assert text.count(f'\n{DEFINITION_SEPARATOR}\nMSG: builtin_interfaces/Time\n') == 1
    assert 'uint32 nanosec' in text.split('MSG: builtin_interfaces/Time', 1)[1]
    # cached, and the short spelling resolves to the same definition
    assert message_definition('sensor_msgs/msg/JointState') is text
    assert message_definition('sensor_msgs/JointState') == text


def test_message_definition_rules(tmp_path, monkeypatch):
    msg_dir = tmp_path / 'share' / 'aeropend_fake_msgs' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Sample.msg').write_text(
        '# unqualified Header means std_msgs/Header\n'
        'Header header\n'
        'uint8 MODE_A=1  # a constant\n'
        'string<=8 tag "dflt"\n'
        'float64[<=3] small\n'
        'Part[2] parts\n'
        'aeropend_fake_msgs/Part[] more_parts\n'
        'builtin_interfaces/Duration age\n'
    )
    (msg_dir / 'Part.msg').write_text('int32 id 7\nstd_msgs/Header header\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    text = message_definition('aeropend_fake_msgs/msg/Sample')
    sections = [line for line in text.splitlines() if line.startswith('MSG: ')]
    assert sections == [
        'MSG: aeropend_fake_msgs/Part',
        'MSG: std_msgs/Header',
        'MSG: builtin_interfaces/Time',
        'MSG: builtin_interfaces/Duration',
    ]
    with pytest.raises(LookupError):
        message_definition('aeropend_fake_msgs/msg/Missing')


# ---------------------------------------------------------------------------------------
# BagWriter / BagReader round trip
# ---------------------------------------------------------------------------------------


def test_writer_reader_round_trip(tmp_path):
    bag_dir = tmp_path / 'run1'
    with BagWriter(bag_dir) as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', QOS_YAML)
        bag.add_topic('/chatter', 'std_msgs/msg/String')
        bag.add_topic('/unused', 'std_msgs/msg/String')
        bag.write('/clock', clock_cdr(5, 0), 5_000_000_000)
        bag.write('/chatter', string_cdr('late'), 7_000_000_000, 6_900_000_000)
        bag.write('/chatter', string_cdr('early'), 4_000_000_000)
        bag.write('/clock', clock_cdr(6, 500), 6_000_000_500)
        with pytest.raises(BagError):
            bag.write('/nope', b'', 1)
    bag.close()  # idempotent
    with pytest.raises(BagError, match='closed'):
        bag.write('/clock', clock_cdr(1, 0), 1)

    assert sorted(p.name for p in bag_dir.iterdir()) == ['metadata.yaml', 'run1_0.mcap']
    meta = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['ros_distro'] == 'jazzy'
    assert meta['message_count'] == 4
    assert meta['starting_time'] == {'nanoseconds_since_epoch': 4_000_000_000}
    assert meta['duration'] == {'nanoseconds': 3_000_000_000}
    assert meta['relative_file_paths'] == ['run1_0.mcap']
    assert meta['files'] == [
        {
            'path': 'run1_0.mcap',
            'starting_time': {'nanoseconds_since_epoch': 4_000_000_000},
            'duration': {'nanoseconds': 3_000_000_000},
            'message_count': 4,
        }
    ]
    assert meta['compression_format'] == '' and meta['compression_mode'] == ''
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert topics['/clock']['message_count'] == 2 and topics['/unused']['message_count'] == 0
    clock_meta = topics['/clock']['topic_metadata']
    assert clock_meta['type'] == 'rosgraph_msgs/msg/Clock'
    assert clock_meta['serialization_format'] == 'cdr'
    assert clock_meta['offered_qos_profiles'][0]['reliability'] == 'reliable'

    for path in (bag_dir, bag_dir / 'run1_0.mcap'):
        reader = BagReader(path)
        assert reader.indexed
        assert reader.topics() == {
            '/clock': 'rosgraph_msgs/msg/Clock',
            '/chatter': 'std_msgs/msg/String',
            '/unused': 'std_msgs/msg/String',
        }
        assert reader.message_counts() == {'/clock': 2, '/chatter': 2, '/unused': 0}
        msgs = list(reader.messages())
        assert [m.log_time_ns for m in msgs] == sorted(m.log_time_ns for m in msgs)
        assert msgs[0] == (
            '/chatter',
            'std_msgs/msg/String',
            4_000_000_000,
            4_000_000_000,
            string_cdr('early'),
        )
        assert msgs[-1].publish_time_ns == 6_900_000_000
        assert [m.topic for m in reader.messages(topics=['/clock'])] == ['/clock', '/clock']
        decoded = list(reader.decoded())
        assert [d[2].data for d in decoded if d[0] == '/chatter'] == ['early', 'late']
        clocks = [d[2].clock for d in decoded if d[0] == '/clock']
        assert [(c.sec, c.nanosec) for c in clocks] == [(5, 0), (6, 500)]
        reader.require_topics(['/clock', '/chatter'])
        with pytest.raises(BagError, match='/missing_a, /missing_b'):
            reader.require_topics(['/clock', '/missing_a', '/missing_b'])

    with pytest.raises(BagError, match='not empty'):
        BagWriter(bag_dir)


# ---------------------------------------------------------------------------------------
# Recorder with real CDR from publishers
# ---------------------------------------------------------------------------------------

N_JOINT_STATES = 20
N_CLOCKS = 10


def _spin_until(executor, predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.02)
    return predicate()


@pytest.fixture(scope='module')
def recorded_bag(tmp_path_factory):
    """Publish JointState and Clock from a node, record them with Recorder in-process
    (discovery off: one Context, nothing else on the host can join the recording)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from aeropend_msgs_util.nodes.recorder_node import Recorder

    from inprocess import local_context

    bag_dir = tmp_path_factory.mktemp('rec') / 'recorded'
    ctx = local_context()
    executor = SingleThreadedExecutor(context=ctx)
    recorder = talker = None
    try:
        talker = rclpy.create_node('talker', context=ctx)
        js_pub = talker.create_publisher(JointState, 'joint_states', 10)
        clock_pub = talker.create_publisher(
            Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )
        # topics unset: record everything in the namespace (+ /clock), by discovery
        recorder = Recorder(
            context=ctx, parameter_overrides=[Parameter('bag_dir', value=str(bag_dir))]
        )
        executor.add_node(talker)
        executor.add_node(recorder)
        assert _spin_until(executor, lambda: recorder.matched(['/joint_states', 'clock']), 5.0)
        sent_js, sent_clock = [], []
        for i in range(N_JOINT_STATES):
            msg = JointState(
                name=['pivot', 'prop'],
                position=[0.1 * i, -0.5],
                velocity=[float(i), 2.0],
                effort=[],
            )
            msg.header.stamp.sec = 100 + i
            msg.header.stamp.nanosec = 1000 * i
            msg.header.frame_id = f'frame{i}'
            js_pub.publish(msg)
            sent_js.append(msg)
            if i % 2 == 0:
                c = Clock()
                c.clock.sec, c.clock.nanosec = 100 + i, 42
                clock_pub.publish(c)
                sent_clock.append(c)
            executor.spin_once(timeout_sec=0.002)
        total = N_JOINT_STATES + N_CLOCKS
        assert _spin_until(executor, lambda: recorder.message_count >= total, 5.0), (
            f'recorded {recorder.message_count} of {total}'
        )
        assert recorder.recorded_topics == {
            '/joint_states': 'sensor_msgs/msg/JointState',
            '/clock': 'rosgraph_msgs/msg/Clock',
        }
    finally:
        if recorder is not None:
            recorder.destroy_node()  # closes the bag
        if talker is not None:
            talker.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
    return bag_dir, sent_js, sent_clock


def test_recorded_bag_opens_with_rosbags(recorded_bag):
    from rosbags.highlevel import AnyReader

    bag_dir, sent_js, sent_clock = recorded_bag
    with AnyReader([bag_dir]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == {'/joint_states', '/clock'}
        assert conns['/joint_states'].msgtype == 'sensor_msgs/msg/JointState'
        assert conns['/clock'].msgtype == 'rosgraph_msgs/msg/Clock'
        assert conns['/joint_states'].msgcount == N_JOINT_STATES
        assert conns['/clock'].msgcount == N_CLOCKS
        got_js, got_clock = [], []
        for conn, _t, raw in reader.messages(connections=reader.connections):
            msg = reader.deserialize(raw, conn.msgtype)
            (got_js if conn.topic == '/joint_states' else got_clock).append(msg)
    assert len(got_js) == N_JOINT_STATES and len(got_clock) == N_CLOCKS
    for sent, got in zip(sent_js, got_js, strict=True):
        assert list(got.name) == list(sent.name)
        assert list(got.position) == pytest.approx(list(sent.position))
        assert list(got.velocity) == pytest.approx(list(sent.velocity))
        assert len(got.effort) == 0
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (
            sent.header.stamp.sec,
            sent.header.stamp.nanosec,
        )
        assert got.header.frame_id == sent.header.frame_id
    assert [(c.clock.sec, c.clock.nanosec) for c in got_clock] == [
        (c.clock.sec, c.clock.nanosec) for c in sent_clock
    ]


def test_recorded_mcap_opens_with_mcap_ros2(recorded_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag_dir, sent_js, sent_clock = recorded_bag
    mcap_path = bag_dir / 'recorded_0.mcap'
    with open(mcap_path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == N_JOINT_STATES + N_CLOCKS
        assert summary.chunk_indexes
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        assert all('offered_qos_profiles' in c.metadata for c in summary.channels.values())
        js = [
            x.decoded_message
            for x in reader.iter_decoded_messages()
            if x.channel.topic == '/joint_states'
        ]
    assert [m.header.frame_id for m in js] == [m.header.frame_id for m in sent_js]
    assert [list(m.position) for m in js] == [list(m.position) for m in sent_js]

    reader = BagReader(bag_dir)
    assert reader.message_counts() == {'/joint_states': N_JOINT_STATES, '/clock': N_CLOCKS}
    clocks = [m.clock.sec for t, _lt, m in reader.decoded(['/clock'])]
    assert clocks == [c.clock.sec for c in sent_clock]
    meta = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    for entry in meta['topics_with_message_count']:
        tm = entry['topic_metadata']
        assert tm['type_description_hash'].startswith('RIHS01_')
        assert tm['offered_qos_profiles'][0]['reliability'] == 'reliable'


# ---------------------------------------------------------------------------------------
# Bad bags
# ---------------------------------------------------------------------------------------


def test_missing_path(tmp_path):
    missing = tmp_path / 'nope'
    with pytest.raises(BagError, match='nope.*does not exist'):
        within(5, BagReader, missing)


def test_empty_dir(tmp_path):
    empty = tmp_path / 'empty_bag'
    empty.mkdir()
    with pytest.raises(BagError, match='empty_bag.*no metadata.yaml and no .mcap'):
        within(5, BagReader, empty)


def test_text_file_renamed_mcap(tmp_path):
    fake = tmp_path / 'notes.mcap'
    fake.write_text('just some text, definitely not MCAP\n' * 10)
    with pytest.raises(BagError, match='notes.mcap.*not an MCAP file'):
        within(5, BagReader, fake)
    folder = tmp_path / 'folder_bag'
    folder.mkdir()
    shutil.copy(fake, folder / 'folder_bag_0.mcap')
    with pytest.raises(BagError, match='folder_bag_0.mcap.*bad magic'):
        within(5, BagReader, folder)


def test_mcap_without_summary_is_read_linearly(tmp_path):
    from mcap.writer import CompressionType, IndexType, Writer

    path = tmp_path / 'nosummary.mcap'
    with open(path, 'wb') as f:
        w = Writer(
            f,
            compression=CompressionType.NONE,
            index_types=IndexType.NONE,
            use_chunking=False,
            use_statistics=False,
            use_summary_offsets=False,
            repeat_channels=False,
            repeat_schemas=False,
        )
        w.start(profile='ros2')
        sid = w.register_schema(
            'rosgraph_msgs/msg/Clock',
            'ros2msg',
            message_definition('rosgraph_msgs/msg/Clock').encode(),
        )
        cid = w.register_channel('/clock', 'cdr', sid, {'offered_qos_profiles': ''})
        for t in (3, 1, 2):
            w.add_message(cid, t * 10**9, clock_cdr(t, 0), t * 10**9)
        w.finish()
    reader = within(5, BagReader, path)
    assert not reader.indexed
    assert reader.message_counts() == {'/clock': 3}
    assert [m.clock.sec for _t, _lt, m in reader.decoded()] == [1, 2, 3]


def test_bag_cut_in_half_is_read_as_unfinished(recorded_bag, tmp_path):
    """The recorded bag cut in the middle of its first chunk (its only one, unless the
    recorder's wall-clock deadline ended more): nothing complete is left, and the reader
    says so instead of refusing the file (alone or in its folder)."""
    from mcap.reader import make_reader

    bag_dir = recorded_bag[0]
    data = (bag_dir / 'recorded_0.mcap').read_bytes()
    with open(bag_dir / 'recorded_0.mcap', 'rb') as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    half = chunk.chunk_start_offset + chunk.chunk_length // 2
    cut = tmp_path / 'cut_0.mcap'
    cut.write_bytes(data[:half])
    reader = within(5, BagReader, cut)
    assert reader.unfinished and not reader.indexed
    assert reader.message_count == 0 and list(reader.messages()) == []
    assert reader.warning == (
        f'{cut}: unfinished bag (no summary: recorder killed?): read 0 messages from its '
        f'complete chunks, skipped a truncated chunk at the end '
        f'({half - chunk.chunk_start_offset} bytes); `aeropend reindex {cut}` '
        'repairs it'
    )
    folder = tmp_path / 'cutbag'
    folder.mkdir()
    shutil.copy(bag_dir / 'metadata.yaml', folder / 'metadata.yaml')
    (folder / 'recorded_0.mcap').write_bytes(data[:half])
    reader = within(5, BagReader, folder)
    assert reader.unfinished and f'`aeropend reindex {folder}` repairs it' in reader.warning
    # the file alone, as the warning says: rebuilt in place, empty, and finished
    report = reindex(cut)
    assert report.kept == {} and report.dropped.startswith('a truncated chunk at the end')
    assert BagReader(cut).indexed and sorted(p.name for p in tmp_path.iterdir()) == [
        'cut_0.mcap',
        'cutbag',
    ]


def test_corrupt_chunk_fails_while_reading(recorded_bag, tmp_path):
    """Summary intact but chunk bytes damaged: the indexed read fails mid-way, the
    non-indexed fallback fails too, and iteration raises BagError (no hang)."""
    bag_dir = recorded_bag[0]
    data = bytearray((bag_dir / 'recorded_0.mcap').read_bytes())
    with open(bag_dir / 'recorded_0.mcap', 'rb') as f:
        from mcap.reader import make_reader

        chunk = make_reader(f).get_summary().chunk_indexes[0]
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle : middle + 16] = b'\xff' * 16
    bad = tmp_path / 'bad_0.mcap'
    bad.write_bytes(bytes(data))
    reader = within(5, BagReader, bad)
    with pytest.raises(BagError, match='bad_0.mcap.*truncated or corrupt'):
        within(5, lambda: list(reader.messages()))


# ---------------------------------------------------------------------------------------
# The recorder executable finalizes the bag on SIGTERM
# ---------------------------------------------------------------------------------------


def test_main_finalizes_bag_on_sigterm(tmp_path):
    bag_dir = tmp_path / 'sigterm_bag'
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(SRC), env.get('PYTHONPATH')]))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'aeropend_msgs_util.nodes.recorder_node',
            '--ros-args',
            '-p',
            f'bag_dir:={bag_dir}',
            '-p',
            'topics:=[/chatter]',
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 10
        while not (bag_dir / 'sigterm_bag_0.mcap').exists():
            assert proc.poll() is None, proc.stdout.read().decode()
            assert time.monotonic() < deadline, 'recorder did not start'
            time.sleep(0.05)
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out.decode()
    assert (bag_dir / 'metadata.yaml').is_file(), out.decode()
    reader = BagReader(bag_dir)
    assert reader.indexed and reader.message_counts() == {}


# ---------------------------------------------------------------------------------------
# Crash safety: metadata.yaml from the start, flush(), SIGKILL, unfinished bags, reindex
# ---------------------------------------------------------------------------------------

# sensor_msgs/msg/JointState's real type hash (rosbags checks it against the schema)
TYPE_HASH = 'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e'


def read_metadata(bag_dir):
    return yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def test_metadata_yaml_is_written_at_creation_and_by_flush(tmp_path):
    """metadata.yaml exists before the first message; flush() ends a chunk that a plain
    front-to-back read finds on disk while the writer is still open (this also catches
    an mcap upgrade that changes what Writer.flush() does), and updates metadata.yaml."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader

    bag_dir = tmp_path / 'live'
    bag = BagWriter(bag_dir, custom_data={'rig': 'breganon2021'})
    meta = read_metadata(bag_dir)
    assert meta['message_count'] == 0
    assert meta['relative_file_paths'] == ['live_0.mcap']
    assert meta['files'][0]['path'] == 'live_0.mcap'
    assert meta['custom_data'] == {'rig': 'breganon2021', 'messages_lost': '{}'}
    reader = BagReader(bag_dir)  # an empty, unfinished bag is readable at once
    assert reader.unfinished and reader.message_count == 0
    bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    for k in range(10):
        bag.write('/clock', clock_cdr(k, 0), k * 10**9)
    bag.flush()

    def records_on_disk(**options):
        found = []
        with open(bag.mcap_path, 'rb') as f:
            with pytest.raises(EndOfFile):  # no footer yet: the file ends after the chunk
                for record in StreamReader(f, validate_crcs=True, **options).records:
                    found.append(record)
        return found

    assert sum(isinstance(r, Chunk) for r in records_on_disk(emit_chunks=True)) == 1
    messages = [r for r in records_on_disk() if isinstance(r, Message)]
    assert [m.log_time for m in messages] == [k * 10**9 for k in range(10)]
    meta = read_metadata(bag_dir)
    assert meta['message_count'] == 10
    assert meta['topics_with_message_count'][0]['message_count'] == 10
    assert meta['custom_data']['messages_lost'] == '{"/clock": 0}'
    assert not (bag_dir / 'metadata.yaml.tmp').exists()
    bag.write('/clock', clock_cdr(10, 0), 10 * 10**9)
    bag.close()
    assert read_metadata(bag_dir)['message_count'] == 11
    with pytest.raises(BagError, match='closed'):
        bag.flush()


def test_set_lost_counts_every_topic_and_reads_back(tmp_path):
    bag_dir = tmp_path / 'lossy'
    with BagWriter(bag_dir) as bag:
        for topic in ('/a', '/b', '/c'):
            bag.add_topic(topic, 'std_msgs/msg/String')
        bag.write('/a', string_cdr('x'), 1)
        bag.set_lost('/a', 2)
        bag.set_lost('/b', 5)
        bag.set_lost('/b', 7)  # absolute: replaces
        with pytest.raises(BagError, match='/nope.*not added'):
            bag.set_lost('/nope', 1)
        for bad in (-1, 1.5, True, '3'):
            with pytest.raises(ValueError, match='integer >= 0'):
                bag.set_lost('/a', bad)
    meta = read_metadata(bag_dir)
    assert json.loads(meta['custom_data']['messages_lost']) == {'/a': 2, '/b': 7, '/c': 0}
    assert BagReader(bag_dir).lost_counts() == {'/a': 2, '/b': 7, '/c': 0}
    # the MCAP alone says it too (its rosbag2 metadata record)
    assert BagReader(bag_dir / 'lossy_0.mcap').lost_counts() == {'/a': 2, '/b': 7, '/c': 0}
    # a bag that does not say
    (bag_dir / 'metadata.yaml').write_text(
        (bag_dir / 'metadata.yaml').read_text().replace('messages_lost', 'other_label')
    )
    assert BagReader(bag_dir).lost_counts() == {}
    (bag_dir / 'metadata.yaml').write_text(
        (bag_dir / 'metadata.yaml')
        .read_text()
        .replace('other_label', 'messages_lost')
        .replace('"/b": 7', '"/b": -7')
    )
    with pytest.raises(BagError, match='metadata.yaml: custom_data messages_lost must map'):
        BagReader(bag_dir).lost_counts()
    with pytest.raises(ValueError, match='reserved'):
        BagWriter(tmp_path / 'other', custom_data={'messages_lost': '{}'})


@pytest.mark.parametrize(
    'where, reason',
    [
        ('under_file', 'is a file, not a folder'),
        ('proc', 'cannot create bag'),
        ('sys', 'cannot create bag: Operation not permitted'),
        ('is_file', 'path exists and is not a folder'),
    ],
)
def test_unwritable_bag_dir_is_one_line_bag_error(tmp_path, where, reason):
    (tmp_path / 'plain_file').write_text('x')
    bag_dir = {
        'under_file': tmp_path / 'plain_file' / 'bag',
        'proc': Path('/proc/aeropend_bag'),
        'sys': Path('/sys/aeropend_bag'),  # read-only even for root
        'is_file': tmp_path / 'plain_file',
    }[where]
    with pytest.raises(BagError) as info:
        BagWriter(bag_dir)
    text = str(info.value)
    assert text.startswith(f'{bag_dir}: ') and reason in text and '\n' not in text


def test_metadata_that_is_not_yaml_is_one_line(tmp_path):
    bag_dir = tmp_path / 'bag'
    with BagWriter(bag_dir) as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    (bag_dir / 'metadata.yaml').write_text('rosbag2_bagfile_information:\n  a: [1,\n  b: c: d\n')
    with pytest.raises(BagError) as info:
        BagReader(bag_dir)
    assert str(info.value) == (
        f'{bag_dir / "metadata.yaml"}: bag metadata is not valid YAML '
        "(line 3, column 7: expected ',' or ']', but got ':')"
    )


KILLED_WRITER = """
import sys
from aeropend_msgs_util import cdr
from aeropend_msgs_util.bag import BagWriter

n_flushed, n_after, qos, type_hash = int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5]
bag = BagWriter(sys.argv[1], custom_data={'scenario': 'killed'})
bag.add_topic('/k/encoder', 'sensor_msgs/msg/JointState', qos, type_hash)
bag.add_topic('/k/sigma', 'std_msgs/msg/Int32')
def encoder(k):
    return cdr.encode_joint_state(0, k * 1_000_000, name=['pivot'], position=[k * 0.001])
for k in range(n_flushed):
    bag.write('/k/encoder', encoder(k), k * 1_000_000, k * 1_000_000 + 500)
    bag.write('/k/sigma', cdr.encode_int32(k % 5), k * 1_000_000)
bag.set_lost('/k/sigma', 3)
bag.flush()
bag.add_topic('/k/quiet', 'std_msgs/msg/String')
bag.flush()    # no chunk (nothing new), but metadata.yaml now lists /k/quiet
for k in range(n_flushed, n_flushed + n_after):   # never flushed: lost with the process
    bag.write('/k/encoder', encoder(k), k * 1_000_000)
print('flushed', flush=True)
sys.stdin.read()
"""


def killed_bag(bag_dir: Path, n_flushed: int, n_after: int) -> None:
    """A bag whose writer was SIGKILLed after flush() (and a few unflushed writes)."""
    import select

    proc = subprocess.Popen(
        [
            sys.executable,
            '-c',
            KILLED_WRITER,
            str(bag_dir),
            str(n_flushed),
            str(n_after),
            QOS_YAML,
            TYPE_HASH,
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 60)
        assert ready, 'the writer did not flush within 60 s'
        line = proc.stdout.readline()
        assert line == b'flushed\n', line + proc.stderr.read()
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL


def test_sigkill_after_flush_loses_only_unflushed_and_reindex_repairs(tmp_path):
    from rosbags.highlevel import AnyReader

    n = 1500
    bag_dir = tmp_path / 'killed'
    killed_bag(bag_dir, n, 200)
    assert not (bag_dir / 'killed_0.mcap').read_bytes().endswith(b'\x89MCAP0\r\n')
    meta = read_metadata(bag_dir)
    assert meta['message_count'] == 2 * n  # as of the last flush
    assert [t['topic_metadata']['name'] for t in meta['topics_with_message_count']] == [
        '/k/encoder',
        '/k/sigma',
        '/k/quiet',
    ]

    reader = BagReader(bag_dir)
    assert reader.unfinished and not reader.indexed
    mcap_path = bag_dir / 'killed_0.mcap'
    assert reader.warning == (
        f'{mcap_path}: unfinished bag (no summary: recorder killed?): read {2 * n} '
        f'messages from its complete chunks; `aeropend reindex {bag_dir}` repairs it'
    )
    assert reader.message_counts() == {'/k/encoder': n, '/k/sigma': n}
    assert reader.lost_counts() == {'/k/encoder': 0, '/k/sigma': 3, '/k/quiet': 0}
    before = list(reader.messages())
    encoder = [m for m in before if m.topic == '/k/encoder']
    assert [m.log_time_ns for m in encoder] == [k * 1_000_000 for k in range(n)]
    assert [m.publish_time_ns for m in encoder] == [k * 1_000_000 + 500 for k in range(n)]

    # the same without metadata.yaml: the .mcap of the folder is read
    bare = tmp_path / 'bare'
    bare.mkdir()
    shutil.copy(mcap_path, bare / 'killed_0.mcap')
    assert BagReader(bare).message_counts() == {'/k/encoder': n, '/k/sigma': n}

    report = reindex(bag_dir)
    assert not report.already_indexed and report.dropped == ''
    assert report.kept == {'/k/encoder': n, '/k/sigma': n, '/k/quiet': 0}
    assert str(report) == (
        f'{bag_dir}: reindexed: kept {2 * n} messages (/k/encoder {n}, '
        f'/k/sigma {n}, /k/quiet 0); dropped nothing'
    )
    assert sorted(p.name for p in bag_dir.iterdir()) == ['killed_0.mcap', 'metadata.yaml']

    reader = BagReader(bag_dir)
    assert reader.indexed and not reader.unfinished
    record = reader.repaired()  # issue 25: the bag keeps that it was repaired
    assert record['last_complete_chunk_end_ns'] == (n - 1) * 1_000_000
    assert record['bytes_dropped'] == 0 and record['dropped'] == ''
    assert reader.warning.startswith(f'{bag_dir}: repaired by reindex at {record["at"]}')
    assert reader.message_counts() == {'/k/encoder': n, '/k/sigma': n, '/k/quiet': 0}
    assert list(reader.messages()) == before
    assert reader.lost_counts() == {'/k/encoder': 0, '/k/sigma': 3, '/k/quiet': 0}
    meta = read_metadata(bag_dir)
    assert meta['custom_data']['scenario'] == 'killed'
    assert meta['message_count'] == 2 * n
    assert meta['duration'] == {'nanoseconds': (n - 1) * 1_000_000}
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert topics['/k/encoder']['topic_metadata']['type_description_hash'] == TYPE_HASH
    assert topics['/k/encoder']['topic_metadata']['offered_qos_profiles'][0]['depth'] == 10
    from mcap.reader import make_reader

    with open(mcap_path, 'rb') as f:
        mcap = make_reader(f)
        summary = mcap.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels['/k/encoder'].metadata == {
            'offered_qos_profiles': QOS_YAML,
            'topic_type_hash': TYPE_HASH,
        }
        schemas = {s.name: s.data for s in summary.schemas.values()}
        assert (
            schemas['sensor_msgs/msg/JointState']
            == message_definition('sensor_msgs/msg/JointState').encode()
        )
        sequences = [m.sequence for _s, c, m in mcap.iter_messages(topics=['/k/sigma'])]
        assert sequences == list(range(1, n + 1))

    with AnyReader([bag_dir]) as any_reader:
        counts = {c.topic: c.msgcount for c in any_reader.connections}
        assert counts == {'/k/encoder': n, '/k/sigma': n, '/k/quiet': 0}
        positions = [
            any_reader.deserialize(raw, c.msgtype).position[0]
            for c, _t, raw in any_reader.messages(connections=any_reader.connections)
            if c.topic == '/k/encoder'
        ]
    assert positions == [k * 0.001 for k in range(n)]

    again = reindex(bag_dir)
    assert again.already_indexed and str(again) == f'{bag_dir}: already indexed, left as it is'


def test_truncated_last_chunk_is_skipped_and_reindex_drops_it(tmp_path):
    """A file cut inside its 6th chunk: the first five chunks are read (every message of
    them, nothing after), the warning counts the truncated chunk's bytes, and reindex
    rebuilds a bag of those messages that rosbags reads."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    from aeropend_msgs_util import cdr

    bag_dir = tmp_path / 'cut'
    with BagWriter(bag_dir, chunk_size=8000) as bag:
        bag.add_topic('/c/encoder', 'sensor_msgs/msg/JointState')
        for k in range(2000):
            bag.write('/c/encoder', cdr.encode_joint_state(0, k * 1000, position=[k]), k * 1000)
    mcap_path = bag_dir / 'cut_0.mcap'
    with open(mcap_path, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 10
    sixth = chunks[5]
    cut_at = sixth.chunk_start_offset + sixth.chunk_length // 2
    mcap_path.write_bytes(mcap_path.read_bytes()[:cut_at])
    kept = sixth.message_start_time // 1000  # messages are one per 1000 ns from 0

    reader = BagReader(bag_dir)
    assert reader.unfinished and reader.message_counts() == {'/c/encoder': kept}
    assert [m.log_time_ns for m in reader.messages()] == [k * 1000 for k in range(kept)]
    skipped = cut_at - sixth.chunk_start_offset
    assert reader.warning == (
        f'{mcap_path}: unfinished bag (no summary: recorder killed?): read {kept} messages '
        f'from its complete chunks, skipped a truncated chunk at the end ({skipped} bytes); '
        f'`aeropend reindex {bag_dir}` repairs it'
    )

    report = reindex(bag_dir)
    assert report.kept == {'/c/encoder': kept}
    assert report.dropped == f'a truncated chunk at the end ({skipped} bytes)'
    record = BagReader(bag_dir).repaired()
    assert record['bytes_dropped'] == skipped and record['dropped'] == report.dropped
    assert record['last_complete_chunk_end_ns'] == (kept - 1) * 1000
    with AnyReader([bag_dir]) as any_reader:
        (connection,) = any_reader.connections
        assert connection.msgcount == kept
        stamps = [
            any_reader.deserialize(raw, connection.msgtype).header.stamp.nanosec
            for _c, _t, raw in any_reader.messages()
        ]
    assert stamps == [k * 1000 for k in range(kept)]


def test_corrupt_chunk_of_an_unfinished_bag_stops_the_read_there(tmp_path):
    from mcap.reader import make_reader

    from aeropend_msgs_util import cdr

    bag_dir = tmp_path / 'bad'
    with BagWriter(bag_dir, chunk_size=8000) as bag:
        bag.add_topic('/c/encoder', 'sensor_msgs/msg/JointState')
        for k in range(2000):
            bag.write('/c/encoder', cdr.encode_joint_state(0, k, position=[k]), k)
    mcap_path = bag_dir / 'bad_0.mcap'
    with open(mcap_path, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    data = bytearray(mcap_path.read_bytes()[: chunks[8].chunk_start_offset])  # no summary
    third = chunks[2]
    middle = third.chunk_start_offset + third.chunk_length // 2
    data[middle : middle + 8] = b'\xff' * 8
    mcap_path.write_bytes(bytes(data))
    reader = BagReader(bag_dir)
    assert reader.message_counts() == {'/c/encoder': third.message_start_time}
    assert (
        f'skipped a corrupt chunk at byte {third.chunk_start_offset} and the '
        f'{len(data) - third.chunk_start_offset} bytes from there (CRCValidationError'
        in reader.warning
    )


def test_payloads_are_every_message_per_topic_in_log_time_order(tmp_path):
    bag_dir = tmp_path / 'p'
    with BagWriter(bag_dir) as bag:
        bag.add_topic('/a', 'std_msgs/msg/String')
        bag.add_topic('/b', 'rosgraph_msgs/msg/Clock')
        for t, text in ((30, 'c'), (10, 'a'), (20, 'b'), (10, 'a2')):
            bag.write('/a', string_cdr(text), t)
        bag.write('/b', clock_cdr(1, 0), 5)
    payloads = BagReader(bag_dir).payloads(['/a'])
    assert list(payloads) == ['/a']
    a = payloads['/a']
    assert a.type_name == 'std_msgs/msg/String'
    assert a.log_time_ns.tolist() == [10, 10, 20, 30]
    assert a.data == [string_cdr(x) for x in ('a', 'a2', 'b', 'c')]  # ties: written order
    assert BagReader(bag_dir).payloads()['/b'].data == [clock_cdr(1, 0)]


# --------------------------------------------------------------------------------------
# The recorder executable SIGKILLed, then `aeropend reindex`
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize('run_s', [0.5, 3.0])
def test_a_sigkilled_recorder_loses_under_a_second_and_reindex_repairs_it(
    tmp_path, ros_domain, run_s
):
    """The recorder completes a chunk every FLUSH_PERIOD_S (0.1 s) and rewrites
    metadata.yaml every second: killed, it loses what came since the last chunk, and
    `aeropend reindex` makes the rest a finished bag that rosbags reads."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from aeropend_bringup.cli import main as cli
    from aeropend_bringup.scenario import executable
    from aeropend_msgs_util.runtime.messages import clock, joint_state

    bag_dir = tmp_path / 'bag'
    recorder = subprocess.Popen(
        [
            str(executable('aeropend_msgs_util', 'recorder')),
            '--ros-args',
            '-p',
            'use_sim_time:=true',
            '-p',
            f'bag_dir:={bag_dir}',
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT,
    )
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = rclpy.create_node('source', context=ctx)
    clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(depth=100))
    encoder = node.create_publisher(JointState, '/encoder', QoSProfile(depth=100))
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 30
        while not (clock_pub.get_subscription_count() and encoder.get_subscription_count()):
            assert time.monotonic() < deadline, 'the recorder never subscribed'
            executor.spin_once(timeout_sec=0.05)
        # 200 Hz of sim time, paced by the wall clock, until the kill
        k, t0 = 0, time.monotonic()
        while time.monotonic() - t0 < run_s:
            clock_pub.publish(clock(k * 5_000_000))
            encoder.publish(joint_state(k * 5_000_000, position=[0.001 * k]))
            k += 1
            time.sleep(max(0.0, t0 + k * 0.005 - time.monotonic()))
        t_kill = (k - 1) * 5_000_000
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=10)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert not BagReader(bag_dir).indexed  # killed: no summary
    assert cli(['reindex', str(bag_dir)]) == 0
    with AnyReader([bag_dir]) as reader:
        stamps = [
            reader.deserialize(raw, c.msgtype).header.stamp
            for c, _, raw in reader.messages()
            if c.topic == '/encoder'
        ]
    assert stamps, 'nothing of the run survived'
    last = stamps[-1].sec * 1_000_000_000 + stamps[-1].nanosec
    assert t_kill - last < 1_000_000_000, f'lost {(t_kill - last) / 1e9:.3f} s of the run'
    assert BagReader(bag_dir).repaired()['last_complete_chunk_end_ns'] >= last


def test_the_recorder_says_what_a_writer_published_before_it_reached_it(tmp_path):
    # A volatile reader gets what is published once it is matched: what came before is
    # not a loss, but a bag that starts late (or a restarted node matched late) is said.
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from aeropend_msgs_util.nodes.recorder_node import Recorder

    from inprocess import local_context

    ctx = local_context()
    executor = SingleThreadedExecutor(context=ctx)
    recorder = None
    talker = rclpy.create_node('talker', context=ctx)
    try:
        pub = talker.create_publisher(JointState, 'joint_states', 10)
        for _ in range(4):  # nobody listens yet: sequence numbers 1-4
            pub.publish(JointState(name=['pivot'], position=[0.0]))
        recorder = Recorder(
            context=ctx,
            parameter_overrides=[
                Parameter('bag_dir', value=str(tmp_path / 'bag')),
                Parameter('topics', value=['/joint_states']),
            ],
        )
        executor.add_node(talker)
        executor.add_node(recorder)
        assert _spin_until(executor, lambda: recorder.matched(['/joint_states']), 5.0)
        for _ in range(3):
            pub.publish(JointState(name=['pivot'], position=[1.0]))
        assert _spin_until(executor, lambda: recorder.message_count >= 3, 5.0)
        assert recorder.before_match == {'/joint_states': 4}
        assert recorder.lost == {'/joint_states': 0}
    finally:
        if recorder is not None:
            recorder.destroy_node()
        talker.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)


def test_a_writer_restarted_beside_its_dead_one_still_says_what_it_published_first(
    tmp_path, ros_domain
):
    """A SIGKILLed plant's writer stays in the graph for its Fast DDS lease (20 s), so a
    plant restarted within it made two writers on /encoder, and the recorder said nothing
    of the 2452 samples the new one published before it reached the recorder (a by-hand
    bag, benchmarks/restart_bags.py; a SIGINTed plant's were said). Here the dead writer
    is one that stays silent, and the new one publishes its first 20 while the recorder
    is stopped (SIGSTOP: it cannot match it), the rest once it is back: what it published
    before is said."""
    import rclpy
    from rclpy.context import Context
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState

    from aeropend_bringup.scenario import executable

    log = tmp_path / 'recorder.log'
    with open(log, 'w') as out:
        recorder = subprocess.Popen(
            [
                str(executable('aeropend_msgs_util', 'recorder')),
                '--ros-args',
                '-p',
                f'bag_dir:={tmp_path / "bag"}',
                '-p',
                'topics:=[/joint_states]',
            ],
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    contexts = [Context(), Context()]  # the old plant's participant, the new one's
    for ctx in contexts:
        rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        old = rclpy.create_node('old_plant', context=contexts[0])
        dead = old.create_publisher(JointState, 'joint_states', 10)
        deadline = time.monotonic() + 30
        while dead.get_subscription_count() < 1:
            assert time.monotonic() < deadline and recorder.poll() is None, log.read_text()
            time.sleep(0.05)
        for _ in range(5):
            dead.publish(JointState(name=['pivot'], position=[0.0]))
        assert dead.wait_for_all_acked(Duration(seconds=10))
        recorder.send_signal(signal.SIGSTOP)
        try:
            new = rclpy.create_node('new_plant', context=contexts[1])
            pub = new.create_publisher(JointState, 'joint_states', 10)
            for _ in range(20):
                pub.publish(JointState(name=['pivot'], position=[1.0]))
            assert pub.get_subscription_count() == 0
        finally:
            recorder.send_signal(signal.SIGCONT)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'the recorder never matched the new writer'
            time.sleep(0.05)
        for _ in range(3):
            pub.publish(JointState(name=['pivot'], position=[1.0]))
        assert pub.wait_for_all_acked(Duration(seconds=10))
        assert dead.get_subscription_count() == 1  # the dead writer is still in the graph
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=20) == 0
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
        for ctx in contexts:
            rclpy.try_shutdown(context=ctx)
    text = log.read_text()
    assert (
        '/joint_states: the first sample from a new publisher was its number 21: the 20 it '
        'published before they reached this recorder are not in the bag'
    ) in text, text
    assert '(8 messages; none lost)' in text, text
