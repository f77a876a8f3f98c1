"""The direct CDR decoders (aeropend_msgs_util.cdr) against rclpy's and mcap_ros2's bytes."""

import random
import struct

import numpy as np
import pytest

from aeropend_msgs_util import cdr
from aeropend_msgs_util.bag import message_definition

JOINT_STATE = 'sensor_msgs/msg/JointState'


def mcap_ros2_encoder(type_name):
    from mcap_ros2._dynamic import serialize_dynamic

    return serialize_dynamic(type_name, message_definition(type_name))[type_name]


def mcap_ros2_decoder(type_name):
    from mcap_ros2._dynamic import generate_dynamic

    return generate_dynamic(type_name, message_definition(type_name))[type_name]


def random_joint_states(seed: int, n: int):
    """JointState fields with every awkward case: empty arrays, several joints, odd
    lengths of frame id and names (so later fields need alignment padding), negative
    seconds, NaN/inf/-0.0 and subnormal values."""
    rng = random.Random(seed)
    specials = [float('nan'), float('inf'), -float('inf'), -0.0, 5e-324, 1.5]
    out = []
    for _ in range(n):

        def values():
            return [
                rng.choice(specials) if rng.random() < 0.2 else rng.uniform(-1e3, 1e3)
                for _ in range(rng.choice((0, 0, 1, 2, 3, 5)))
            ]

        out.append(
            dict(
                sec=rng.randint(-(2**31), 2**31 - 1),
                nanosec=rng.randint(0, 999_999_999),
                frame_id=''.join(rng.choice('abcxyz_') for _ in range(rng.randint(0, 9))),
                name=[
                    ''.join(rng.choice('pivotmr') for _ in range(rng.randint(0, 8)))
                    for _ in range(rng.randint(0, 4))
                ],
                position=values(),
                velocity=values(),
                effort=values(),
            )
        )
    return out


def as_rclpy(fields):
    from sensor_msgs.msg import JointState

    msg = JointState(
        name=fields['name'],
        position=fields['position'],
        velocity=fields['velocity'],
        effort=fields['effort'],
    )
    msg.header.stamp.sec, msg.header.stamp.nanosec = fields['sec'], fields['nanosec']
    msg.header.frame_id = fields['frame_id']
    return msg


def as_mcap_ros2(fields):
    return {
        'header': {
            'stamp': {'sec': fields['sec'], 'nanosec': fields['nanosec']},
            'frame_id': fields['frame_id'],
        },
        **{k: fields[k] for k in ('name', 'position', 'velocity', 'effort')},
    }


def bits(values) -> bytes:
    return np.asarray(values, '<f8').tobytes()


def assert_same_joint_state(got: cdr.JointStateFields, fields: dict) -> None:
    assert (got.sec, got.nanosec, got.frame_id, got.name) == (
        fields['sec'],
        fields['nanosec'],
        fields['frame_id'],
        fields['name'],
    )
    for key in ('position', 'velocity', 'effort'):
        array = getattr(got, key)
        assert array.dtype == np.float64
        assert array.tobytes() == bits(fields[key]), key  # bit for bit, NaN and -0.0 too


def test_joint_state_bit_for_bit_against_rclpy_and_mcap_ros2():
    from rclpy.serialization import serialize_message

    encode = mcap_ros2_encoder(JOINT_STATE)
    decode_generic = mcap_ros2_decoder(JOINT_STATE)
    cases = random_joint_states(seed=7, n=400)
    odd_alignment = 0
    for fields in cases:
        rclpy_bytes = serialize_message(as_rclpy(fields))
        mcap_bytes = bytes(encode(as_mcap_ros2(fields)))
        for data in (rclpy_bytes, mcap_bytes):
            assert_same_joint_state(cdr.decode_joint_state(data), fields)
        # and what mcap_ros2's generic decoder reads agrees with ours
        generic = decode_generic(mcap_bytes)
        assert bits(generic.position) == cdr.decode_joint_state(mcap_bytes).position.tobytes()
        # our encoder writes exactly mcap_ros2's bytes (zero padding, nothing trailing)
        assert cdr.encode_joint_state(**fields) == mcap_bytes
        odd_alignment += len(fields['frame_id']) % 2 == 0  # length + NUL is odd
    assert odd_alignment > 100  # the cases really exercise the padding


def test_joint_state_layout_by_hand():
    """frame_id 'ab' (3 bytes with NUL) forces a 1-byte pad before the name count; the
    position count then ends at body offset 36, so 4 pad bytes come before the double."""
    data = cdr.encode_joint_state(3, 7, frame_id='ab', name=['pivot'], position=[1.5])
    body = data[4:]
    assert body[8:12] == struct.pack('<I', 3) and body[12:15] == b'ab\x00'
    assert body[15:16] == b'\x00'  # pad to 4
    assert body[16:20] == struct.pack('<I', 1)  # one name
    assert body[32:36] == struct.pack('<I', 1) and body[36:40] == bytes(4)  # pad to 8
    assert body[40:48] == struct.pack('<d', 1.5)
    assert body[48:56] == bytes(8)  # two empty arrays
    assert len(data) == 60


def test_int32_and_string_against_rclpy():
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Int32, String

    for value in (0, 1, -1, 7, 2**31 - 1, -(2**31)):
        data = serialize_message(Int32(data=value))
        assert cdr.decode_int32(data) == value
        assert cdr.encode_int32(value) == data
    for text in ('', 'h', 'hinf', 'switched', 'ünïcode'):
        data = serialize_message(String(data=text))
        assert cdr.decode_string(data) == text
        assert cdr.encode_string(text) == bytes(
            mcap_ros2_encoder('std_msgs/msg/String')({'data': text})
        )
    column = cdr.int32_column([cdr.encode_int32(v) for v in (3, -4, 5)])
    assert column.tolist() == [3, -4, 5] and column.dtype == np.int64
    assert cdr.string_column([cdr.encode_string('a'), cdr.encode_string('')]) == ['a', '']


def test_joint_state_column_equals_one_by_one_for_mixed_layouts():
    """Most messages share a layout (the numpy path), some do not: a longer frame id,
    more joints, garbage padding as rclpy leaves it, too few values. The column equals
    decoding each message alone."""
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(3)
    payloads, expected = [], []
    for k in range(300):
        fields = dict(
            sec=k // 100,
            nanosec=(k % 100) * 10_000_000,
            frame_id='',
            name=['left_motor', 'right_motor'],
            position=[],
            velocity=[],
            effort=list(rng.normal(size=2)),
        )
        if k % 37 == 5:
            fields['frame_id'] = 'odd'
        if k % 53 == 7:
            fields['name'] = ['a', 'b', 'c']
            fields['effort'] = list(rng.normal(size=3))
        if k % 71 == 3:
            fields['effort'] = fields['effort'][:1]  # too few for width 2
        data = (
            serialize_message(as_rclpy(fields)) if k % 3 == 0 else cdr.encode_joint_state(**fields)
        )
        payloads.append(data)
        expected.append(fields)
    column = cdr.joint_state_column(payloads, 'effort', 2)
    for i, fields in enumerate(expected):
        assert (column.sec[i], column.nanosec[i]) == (fields['sec'], fields['nanosec'])
        if len(fields['effort']) >= 2:
            assert column.complete[i]
            assert column.values[i].tobytes() == bits(fields['effort'][:2])
        else:
            assert not column.complete[i] and np.isnan(column.values[i]).all()
    assert column.complete.sum() == sum(len(f['effort']) >= 2 for f in expected)
    empty = cdr.joint_state_column([], 'position', 1)
    assert empty.values.shape == (0, 1)


def test_bad_bytes_are_cdr_errors_naming_what_is_wrong():
    good = cdr.encode_joint_state(1, 2, name=['pivot'], position=[0.5])
    with pytest.raises(cdr.CdrError, match='not little-endian CDR'):
        cdr.decode_joint_state(b'\x00\x00' + good[2:])  # big-endian header
    with pytest.raises(cdr.CdrError, match='truncated'):
        cdr.decode_joint_state(good[:-6])
    with pytest.raises(cdr.CdrError, match='truncated'):
        cdr.decode_joint_state(good[:14])
    with pytest.raises(cdr.CdrError, match='shorter than the CDR header'):
        cdr.decode_int32(b'\x00')
    with pytest.raises(cdr.CdrError, match='truncated'):
        cdr.decode_string(cdr.encode_string('hello')[:-2])
    with pytest.raises(cdr.CdrError, match='not little-endian'):
        cdr.joint_state_column([good, b'\x00\x00' + good[2:]], 'position', 1)
