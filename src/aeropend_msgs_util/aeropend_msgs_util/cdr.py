"""Direct CDR decoding of the message types the aeropend topics carry (ROS-free).

mcap_ros2's dynamic decoder builds a Python object per message (about 10 µs each), which
made ``aeropend metrics`` of a 60 s, 1 kHz bag take minutes. These decoders read the three
types the graph publishes (``sensor_msgs/msg/JointState``, ``std_msgs/msg/Int32``,
``std_msgs/msg/String``) straight from the bytes, and the column functions decode a whole
topic at once with numpy when its messages share one layout (they do: one writer, the same
joint names), falling back to one message at a time for those that do not.

The wire format is little-endian CDR (XCDR1, as Fast DDS writes it for ROS 2): a 4-byte
encapsulation header (``00 01`` + 2 option bytes), then the fields, each aligned to its own
size *relative to the end of that header* (4 for int32/uint32 and sequence/string
lengths, 8 for float64). A string is a uint32 length that counts its NUL, the bytes, the
NUL. An empty sequence has no alignment padding after its length. Padding bytes carry no
meaning: rclpy's ``serialize_message`` leaves them uninitialized and appends up to 8
garbage bytes at the end, so nothing here reads them.

The encoders write the same bytes as mcap_ros2's encoder (zero padding, no trailing
bytes), which rosbags accepts: they make test and benchmark bags.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from typing import NamedTuple

import numpy as np

__all__ = [
    'FAST_TYPES',
    'CdrError',
    'JointStateColumn',
    'JointStateFields',
    'decode_clock',
    'decode_int32',
    'decode_joint_state',
    'decode_string',
    'encode_int32',
    'encode_joint_state',
    'encode_string',
    'int32_column',
    'joint_state_column',
    'joint_value',
    'string_column',
]

#: the one joint of the aeropendulum: its angle, torques and reference are this joint's
PIVOT = 'pivot'
JOINT_STATE = 'sensor_msgs/msg/JointState'
INT32 = 'std_msgs/msg/Int32'
STRING = 'std_msgs/msg/String'
#: The types decoded here; others go to the generic (mcap_ros2) decoder.
FAST_TYPES = frozenset({JOINT_STATE, INT32, STRING})
JOINT_STATE_ARRAYS = ('position', 'velocity', 'effort')

#: Representation identifier of little-endian CDR (the first two header bytes).
CDR_LE = b'\x00\x01'
_HEADER = 4  # encapsulation header; alignment counts from its end
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_I32 = struct.Struct('<i')


class CdrError(ValueError):
    """Bytes that are not the little-endian CDR of the expected type (says where and why)."""


class JointStateFields(NamedTuple):
    """A decoded ``sensor_msgs/msg/JointState``; the arrays are float64, bit for bit."""

    sec: int
    nanosec: int
    frame_id: str
    name: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class JointStateColumn(NamedTuple):
    """One field of every JointState of a topic, in message order.

    ``values[i]`` holds the first ``width`` entries of the field of message ``i`` where
    ``complete[i]`` (the message had at least ``width``); NaN elsewhere.
    """

    sec: np.ndarray  # int64
    nanosec: np.ndarray  # int64
    values: np.ndarray  # (n, width) float64
    complete: np.ndarray  # (n,) bool


class _Layout(NamedTuple):
    """Where things are in one serialized JointState."""

    structure: list[tuple[int, int]]  # byte ranges of header id, lengths, string bytes
    arrays: dict[str, tuple[int, int]]  # field -> (offset of the first float64, count)


# --------------------------------------------------------------------------------------
# Decoding one message
# --------------------------------------------------------------------------------------


def _check_header(data: bytes, type_name: str) -> None:
    if len(data) < _HEADER:
        raise CdrError(f'{type_name}: {len(data)} bytes, shorter than the CDR header')
    if data[:2] != CDR_LE:
        raise CdrError(
            f'{type_name}: encapsulation {data[:2].hex()} is not little-endian CDR (0001)'
        )


def _aligned(pos: int, size: int) -> int:
    """``pos`` moved up to a multiple of ``size`` counted from the end of the header."""
    return pos + (-(pos - _HEADER)) % size


def _u32(data: bytes, pos: int, what: str) -> int:
    if pos + 4 > len(data):
        raise CdrError(f'truncated at byte {pos} of {len(data)} (reading {what})')
    return _U32.unpack_from(data, pos)[0]


def _string(data: bytes, pos: int, structure: list, what: str) -> tuple[str, int]:
    """Read a CDR string at (4-aligned) ``pos``: return its text and the position after it."""
    pos = _aligned(pos, 4)
    length = _u32(data, pos, what)
    end = pos + 4 + length
    if end > len(data):
        raise CdrError(
            f'truncated at byte {len(data)}: {what} of {length} bytes starts at byte {pos + 4}'
        )
    structure.append((pos, end))
    # length counts the NUL; a zero length (no NUL at all) is an empty string too
    raw = data[pos + 4 : end - 1] if length else b''
    try:
        return raw.decode('utf-8'), end
    except UnicodeDecodeError as exc:
        raise CdrError(f'{what} at byte {pos + 4} is not UTF-8: {exc.reason}') from None


def _parse_joint_state(data: bytes) -> tuple[JointStateFields, _Layout]:
    _check_header(data, JOINT_STATE)
    if len(data) < _HEADER + 8:
        raise CdrError(f'truncated at byte {len(data)} (reading header.stamp)')
    structure = [(0, 2)]
    sec, nanosec = _STAMP.unpack_from(data, _HEADER)
    frame_id, pos = _string(data, _HEADER + 8, structure, 'header.frame_id')
    pos = _aligned(pos, 4)
    count = _u32(data, pos, 'name length')
    structure.append((pos, pos + 4))
    pos += 4
    names = []
    for i in range(count):
        name, pos = _string(data, pos, structure, f'name[{i}]')
        names.append(name)
    arrays, offsets = {}, {}
    for field in JOINT_STATE_ARRAYS:
        pos = _aligned(pos, 4)
        count = _u32(data, pos, f'{field} length')
        structure.append((pos, pos + 4))
        pos += 4
        if count:  # an empty sequence is not followed by alignment padding
            pos = _aligned(pos, 8)
        end = pos + 8 * count
        if end > len(data):
            raise CdrError(
                f'truncated at byte {len(data)}: {field} of {count} float64 starts at byte {pos}'
            )
        arrays[field] = np.frombuffer(data, '<f8', count, pos).astype(np.float64)
        offsets[field] = (pos, count)
        pos = end
    fields = JointStateFields(
        sec, nanosec, frame_id, names, arrays['position'], arrays['velocity'], arrays['effort']
    )
    return fields, _Layout(structure, offsets)


def decode_joint_state(data: bytes) -> JointStateFields:
    """Decode the CDR of one ``sensor_msgs/msg/JointState``.

    Parameters
    ----------
    data : bytes
        The serialized message, encapsulation header included (what a raw subscription or
        a bag holds).

    Returns
    -------
    JointStateFields
        Stamp, frame id, joint names and the three float64 arrays, bit for bit.

    Raises
    ------
    CdrError
        The bytes are not little-endian CDR of a JointState (truncated, big-endian, ...).

    Examples
    --------
    >>> from aeropend_msgs_util.cdr import decode_joint_state, encode_joint_state
    >>> data = encode_joint_state(12, 500, name=['pivot'], position=[0.25], velocity=[-1.5])
    >>> msg = decode_joint_state(data)
    >>> msg.sec, msg.nanosec, msg.name, msg.position.tolist(), msg.effort.size
    (12, 500, ['pivot'], [0.25], 0)
    >>> decode_joint_state(data[:20])
    Traceback (most recent call last):
        ...
    aeropend_msgs_util.cdr.CdrError: truncated at byte 20 of 20 (reading name length)
    """
    return _parse_joint_state(bytes(data))[0]


#: the bytes of an empty frame_id (bytes 12-16) and of the one joint ``pivot`` (20-34),
#: what every aeropend node sends; bytes 17-19 are padding, of any value
_EMPTY_FRAME = b'\x01\x00\x00\x00\x00'
_PIVOT_ONLY = b'\x01\x00\x00\x00\x06\x00\x00\x00pivot\x00'
_F64 = struct.Struct('<d')
_FIELD_INDEX = {f: i for i, f in enumerate(JOINT_STATE_ARRAYS)}


def joint_value(data: bytes, joint: str, field: str) -> tuple[int, float | None, str | None]:
    """Read the stamp (ns) of a serialized JointState and the ``field`` value of ``joint``.

    Returns ``(stamp_ns, value, None)``, or ``(stamp_ns, None, reason)`` with the reason it
    has none.

    An input of a 1 kHz loop reads one number per message: the common layout (empty
    frame_id, the one joint ``pivot``) is read straight at its offsets (about 1 µs where
    rclpy's deserialization into a message object takes 14), anything else through
    :func:`decode_joint_state`. Bytes that are not a JointState give a reason, never an
    exception, and so does one whose position, velocity or effort is neither empty nor
    as long as its names (sensor_msgs/JointState's rule: which value is whose is then
    unknown; issue 25 saw a motor take such an effort for the pivot's torque).
    """
    try:
        if (
            data[:2] == CDR_LE
            and data[12:17] == _EMPTY_FRAME
            and data[20:34] == _PIVOT_ONLY
            and joint == PIVOT
        ):
            sec, nanosec = _STAMP.unpack_from(data, _HEADER)
            stamp = sec * 1_000_000_000 + nanosec
            pos, index, value = 36, _FIELD_INDEX[field], None
            for i in range(3):  # position, velocity, effort, each from a 4-aligned pos
                count = _U32.unpack_from(data, pos)[0]
                pos += 4
                if count > 1:
                    return stamp, None, f'{JOINT_STATE_ARRAYS[i]} has {count} values for 1 name'
                if count:
                    pos += (-(pos - _HEADER)) % 8
                    if i == index:
                        value = _F64.unpack_from(data, pos)[0]
                pos += 8 * count
                pos += (-(pos - _HEADER)) % 4
            if value is None:
                return stamp, None, f'no {field} for joint {joint!r}'
            return stamp, value, None
        fields = decode_joint_state(data)
    except (CdrError, struct.error, KeyError) as exc:
        return 0, None, f'not a JointState: {exc}'
    stamp = fields.sec * 1_000_000_000 + fields.nanosec
    for name in JOINT_STATE_ARRAYS:
        n = len(getattr(fields, name))
        if n and n != len(fields.name):
            return stamp, None, f'{name} has {n} values for {len(fields.name)} names'
    if joint not in fields.name:
        return stamp, None, f'no joint {joint!r} (joints: {fields.name})'
    i = fields.name.index(joint)
    values = getattr(fields, field)
    if i >= len(values):
        return stamp, None, f'no {field} for joint {joint!r}'
    return stamp, float(values[i]), None


def decode_clock(data: bytes) -> int:
    """Return the time (ns) of a serialized ``rosgraph_msgs/msg/Clock``."""
    _check_header(data, 'rosgraph_msgs/msg/Clock')
    if len(data) < _HEADER + 8:
        raise CdrError(f'rosgraph_msgs/msg/Clock: truncated at byte {len(data)}')
    sec, nanosec = _STAMP.unpack_from(data, _HEADER)
    return sec * 1_000_000_000 + nanosec


def decode_int32(data: bytes) -> int:
    """Decode the CDR of one ``std_msgs/msg/Int32`` (see :func:`decode_joint_state`)."""
    _check_header(data, INT32)
    if len(data) < _HEADER + 4:
        raise CdrError(f'{INT32}: truncated at byte {len(data)} (reading data)')
    return _I32.unpack_from(data, _HEADER)[0]


def decode_string(data: bytes) -> str:
    """Decode the CDR of one ``std_msgs/msg/String`` (see :func:`decode_joint_state`)."""
    _check_header(data, STRING)
    return _string(bytes(data), _HEADER, [], 'data')[0]


# --------------------------------------------------------------------------------------
# Decoding a topic at once
# --------------------------------------------------------------------------------------


def _same_length_rows(payloads: Sequence[bytes], indexes: np.ndarray, length: int) -> np.ndarray:
    """Return the messages at ``indexes`` (``length`` bytes each) as an (n, length) array."""
    if len(indexes) == len(payloads):
        joined = b''.join(payloads)
    else:
        joined = b''.join([payloads[i] for i in indexes])
    return np.frombuffer(joined, np.uint8).reshape(len(indexes), length)


def joint_state_column(payloads: Sequence[bytes], field: str, width: int) -> JointStateColumn:
    """Stamps and the first ``width`` values of ``field`` of many JointState messages.

    Messages with the layout of the first one (same length, and the same bytes wherever
    lengths, names and the frame id are: then every value sits at the same offset) are
    decoded together with numpy; any other message is decoded on its own. The result
    equals :func:`decode_joint_state` applied to each message, bit for bit.

    Parameters
    ----------
    payloads : sequence of bytes
        Serialized JointState messages.
    field : {'position', 'velocity', 'effort'}
        The array to read.
    width : int
        How many leading values to keep (>= 1).

    Raises
    ------
    CdrError
        A message is not little-endian CDR of a JointState.
    """
    if field not in JOINT_STATE_ARRAYS:
        raise ValueError(f'field must be one of {JOINT_STATE_ARRAYS}, got {field!r}')
    if width < 1:
        raise ValueError(f'width must be >= 1, got {width}')
    n = len(payloads)
    sec = np.zeros(n, np.int64)
    nanosec = np.zeros(n, np.int64)
    values = np.full((n, width), np.nan)
    complete = np.zeros(n, bool)
    if n == 0:
        return JointStateColumn(sec, nanosec, values, complete)
    _fields, layout = _parse_joint_state(bytes(payloads[0]))
    length = len(payloads[0])
    lengths = np.fromiter(map(len, payloads), np.int64, n)
    candidates = np.flatnonzero(lengths == length)
    rows = _same_length_rows(payloads, candidates, length)
    structure = np.zeros(length, bool)
    for start, end in layout.structure:
        structure[start:end] = True
    conforming = (rows[:, structure] == rows[0, structure]).all(axis=1)
    batch, rows = candidates[conforming], rows[conforming]
    sec[batch] = np.ascontiguousarray(rows[:, 4:8]).view('<i4')[:, 0]
    nanosec[batch] = np.ascontiguousarray(rows[:, 8:12]).view('<u4')[:, 0]
    offset, count = layout.arrays[field]
    if count >= width:
        values[batch] = np.ascontiguousarray(rows[:, offset : offset + 8 * width]).view('<f8')
        complete[batch] = True
    others = np.ones(n, bool)
    others[batch] = False
    for i in np.flatnonzero(others):
        fields = decode_joint_state(payloads[int(i)])
        sec[i], nanosec[i] = fields.sec, fields.nanosec
        array = getattr(fields, field)
        if len(array) >= width:
            values[i] = array[:width]
            complete[i] = True
    return JointStateColumn(sec, nanosec, values, complete)


def int32_column(payloads: Sequence[bytes]) -> np.ndarray:
    """Decode the ``data`` of many ``std_msgs/msg/Int32`` messages, as an int64 array."""
    n = len(payloads)
    lengths = np.fromiter(map(len, payloads), np.int64, n)
    if n and (lengths == 8).all():
        rows = _same_length_rows(payloads, np.arange(n), 8)
        if (rows[:, :2] == np.frombuffer(CDR_LE, np.uint8)).all():
            return np.ascontiguousarray(rows[:, 4:8]).view('<i4')[:, 0].astype(np.int64)
    return np.fromiter((decode_int32(p) for p in payloads), np.int64, n)


def string_column(payloads: Iterable[bytes]) -> list[str]:
    """Decode the ``data`` of many ``std_msgs/msg/String`` messages."""
    return [decode_string(p) for p in payloads]


# --------------------------------------------------------------------------------------
# Encoding (test and benchmark bags)
# --------------------------------------------------------------------------------------


class _Encoder:
    """Appends CDR fields, aligned from the end of the header, zero padded."""

    def __init__(self) -> None:
        self.buf = bytearray(CDR_LE + b'\x00\x00')

    def align(self, size: int) -> None:
        self.buf += bytes(_aligned(len(self.buf), size) - len(self.buf))

    def u32(self, value: int) -> None:
        self.align(4)
        self.buf += _U32.pack(value)

    def string(self, text: str) -> None:
        raw = text.encode('utf-8') + b'\x00'
        self.u32(len(raw))
        self.buf += raw

    def float64s(self, values) -> None:
        values = np.asarray(values, '<f8')
        self.u32(len(values))
        if len(values):
            self.align(8)
            self.buf += values.tobytes()


def encode_joint_state(
    sec: int,
    nanosec: int,
    *,
    frame_id: str = '',
    name: Sequence[str] = (),
    position=(),
    velocity=(),
    effort=(),
) -> bytes:
    """CDR of one ``sensor_msgs/msg/JointState``, byte for byte what mcap_ros2 writes."""
    enc = _Encoder()
    enc.buf += _STAMP.pack(sec, nanosec)
    enc.string(frame_id)
    enc.u32(len(name))
    for joint in name:
        enc.string(joint)
    for values in (position, velocity, effort):
        enc.float64s(values)
    return bytes(enc.buf)


def encode_int32(value: int) -> bytes:
    """CDR of one ``std_msgs/msg/Int32``."""
    return CDR_LE + b'\x00\x00' + _I32.pack(value)


def encode_string(text: str) -> bytes:
    """CDR of one ``std_msgs/msg/String``."""
    enc = _Encoder()
    enc.string(text)
    return bytes(enc.buf)
