"""rosbag2-compatible MCAP bags without rosbag2.

The layout follows what ``ros2 bag record -s mcap`` (rosbag2, Jazzy) produces:

* a bag *folder* holding ``<bagname>_0.mcap`` and ``metadata.yaml``;
* the MCAP file uses profile ``ros2``; every topic is a channel with message
  encoding ``cdr`` and channel metadata ``offered_qos_profiles`` (a YAML string)
  and ``topic_type_hash``; every message type is a schema named like
  ``sensor_msgs/msg/JointState`` with encoding ``ros2msg`` whose data is the
  ``.msg`` text followed by every dependency once, each introduced by a line of
  80 ``=`` and a line ``MSG: pkg/Type``;
* chunked, uncompressed (rosbag2's default for the MCAP plugin), with message
  indexes, chunk indexes, statistics and the summary section, plus a ``rosbag2``
  metadata record holding the serialized bag metadata;
* ``metadata.yaml`` with the ``rosbag2_bagfile_information`` mapping, version 9,
  written when the bag is created and rewritten by every :meth:`BagWriter.flush`, with
  ``messages_lost`` (JSON ``{topic: count}``) in its ``custom_data``.

A bag whose writer was killed has no summary: :class:`BagReader` reads it from its
complete chunks and says so (:attr:`BagReader.warning`); :func:`reindex` repairs it.

This module deliberately does not import rclpy: it only needs ``mcap``,
``mcap_ros2``, ``numpy`` and ``yaml`` so it can be used offline (analysis, tests, CI).
"""

from __future__ import annotations

import functools
import json
import numbers
import os
import re
import shutil
import struct
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, NamedTuple, Optional, Union

import numpy as np
import yaml
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, DataEnd, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer
from mcap_ros2.decoder import DecoderFactory

_SAFE_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)

__all__ = [
    'BAG_VERSION',
    'MESSAGES_LOST_KEY',
    'BagError',
    'BagMessage',
    'BagReader',
    'BagWriter',
    'MessageDefinitionNotFound',
    'ReindexReport',
    'TopicPayloads',
    'message_definition',
    'os_error_reason',
    'os_error_text',
    'reindex',
]

#: rosbag2 metadata version written by Jazzy.
BAG_VERSION = 9
ROS_DISTRO = 'jazzy'
MCAP_MAGIC = b'\x89MCAP0\r\n'
DEFINITION_SEPARATOR = '=' * 80
PathLike = Union[str, 'os.PathLike[str]']

_PRIMITIVE_TYPES = frozenset(
    {
        'bool',
        'byte',
        'char',
        'float32',
        'float64',
        'int8',
        'uint8',
        'int16',
        'uint16',
        'int32',
        'uint32',
        'int64',
        'uint64',
        'string',
        'wstring',
    }
)
_NAME_RE = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')


class BagError(ValueError):
    """A bag cannot be written or read; the message names the file and the problem."""


class MessageDefinitionNotFound(LookupError):
    """No ``.msg`` file was found for a message type."""


# --------------------------------------------------------------------------------------
# Message definitions
# --------------------------------------------------------------------------------------


def _share_dirs() -> list[Path]:
    """Share directories to search: AMENT_PREFIX_PATH entries, then this interpreter's prefix."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    out: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share not in out:
            out.append(share)
    return out


def _split_type(type_name: str) -> tuple[str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'Type')``."""
    parts = type_name.strip().split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        pkg, name = parts[0], parts[2]
    elif len(parts) == 2:
        pkg, name = parts
    else:
        raise ValueError(
            f'message type {type_name!r} is not of the form "pkg/msg/Type" or "pkg/Type"'
        )
    if not (_NAME_RE.match(pkg) and _NAME_RE.match(name)):
        raise ValueError(f'message type {type_name!r} has an invalid package or type name')
    return pkg, name


@functools.lru_cache(maxsize=None)
def _msg_text(pkg: str, name: str) -> str:
    searched = []
    for share in _share_dirs():
        candidate = share / pkg / 'msg' / f'{name}.msg'
        searched.append(str(candidate))
        if candidate.is_file():
            return candidate.read_text(encoding='utf-8')
    raise MessageDefinitionNotFound(
        f'no .msg file for {pkg}/msg/{name}; looked in: ' + ', '.join(searched)
    )


def _base_field_type(token: str) -> str:
    """Strip array (``[]``, ``[3]``, ``[<=5]``) and string bounds (``<=10``) from a field type."""
    base = token.split('[', 1)[0]
    return base.split('<=', 1)[0]


def _dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a .msg text, as sorted unique ``pkg/Type`` names.

    Unqualified names resolve in ``package``, except ``Header`` which means
    ``std_msgs/Header``. Constants (``TYPE NAME=VALUE``) of primitive type and
    default values are ignored since only the first token of a line is a type.
    """
    deps: set[str] = set()
    for raw_line in text.splitlines():
        line = raw_line.strip()
        if not line or line.startswith('#'):
            continue
        token = line.split(None, 1)[0]
        base = _base_field_type(token)
        if base in _PRIMITIVE_TYPES:
            continue
        if '/' in base:
            dep_pkg, dep_name = _split_type(base)
        elif base == 'Header':
            dep_pkg, dep_name = 'std_msgs', 'Header'
        else:
            dep_pkg, dep_name = package, base
        deps.add(f'{dep_pkg}/{dep_name}')
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` text of ``type_name`` as rosbag2 stores it in an MCAP schema.

    The type's own ``.msg`` text comes first, then every (transitive) dependency
    exactly once, depth first in sorted order like rosbag2's
    LocalMessageDefinitionSource, each preceded by ``\\n`` + 80 ``=`` + ``\\nMSG: pkg/Type\\n``.

    Raises:
        ValueError: the type name is malformed.
        MessageDefinitionNotFound: a ``.msg`` file (of the type or a dependency) is missing.
    """
    pkg, name = _split_type(type_name)
    seen = {f'{pkg}/{name}'}

    def expand(dep_pkg: str, dep_name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f'message definition of {type_name} nests too deeply')
        text = _msg_text(dep_pkg, dep_name)
        for dep in _dependencies(text, dep_pkg):
            if dep in seen:
                continue
            seen.add(dep)
            sub_pkg, sub_name = dep.split('/')
            text += f'\n{DEFINITION_SEPARATOR}\nMSG: {dep}\n'
            text += expand(sub_pkg, sub_name, depth - 1)
        return text

    return expand(pkg, name, 50)


# --------------------------------------------------------------------------------------
# Errors of the file system, in one line
# --------------------------------------------------------------------------------------


def os_error_reason(exc: OSError) -> str:
    """Why an OSError happened, in a few words.

    The operating system's text, except where it misleads: creating ``a/b/c`` when ``a``
    is a regular file fails with "Not a directory" or "File exists", so the file is named.
    """
    reason = exc.strerror or str(exc)
    if exc.filename is not None and isinstance(exc, (NotADirectoryError, FileExistsError)):
        path = Path(os.fsdecode(exc.filename))
        for candidate in (path, *path.parents):
            try:
                if candidate.exists():
                    if not candidate.is_dir():
                        return (
                            'exists and is not a folder'
                            if candidate == path
                            else f'{candidate} is a file, not a folder'
                        )
                    break
            except OSError:
                break
    return reason


def os_error_text(exc: OSError) -> str:
    """``'<path>: <reason>'`` for an OSError: what the command line prints."""
    if exc.filename is None:
        return os_error_reason(exc)
    return f'{os.fsdecode(exc.filename)}: {os_error_reason(exc)}'


# --------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------

_COMPRESSION = {
    'none': CompressionType.NONE,
    '': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}

#: custom_data key of metadata.yaml: a JSON object ``{topic: messages the recorder lost}``.
MESSAGES_LOST_KEY = 'messages_lost'


class _TopicInfo:
    __slots__ = (
        'name',
        'type_name',
        'channel_id',
        'qos_yaml',
        'qos_list',
        'type_hash',
        'count',
        'sequence',
        'lost',
    )

    def __init__(self, name, type_name, channel_id, qos_yaml, qos_list, type_hash):
        self.name = name
        self.type_name = type_name
        self.channel_id = channel_id
        self.qos_yaml = qos_yaml
        self.qos_list = qos_list
        self.type_hash = type_hash
        self.count = 0
        self.sequence = 0
        self.lost = 0


def _parse_qos_yaml(topic: str, qos_profiles_yaml: str) -> list:
    if not qos_profiles_yaml or not qos_profiles_yaml.strip():
        return []
    try:
        value = yaml.safe_load(qos_profiles_yaml)
    except yaml.YAMLError as exc:
        raise ValueError(
            f'offered QoS profiles of {topic} are not valid YAML: {_yaml_problem(exc)}'
        ) from None
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
        raise ValueError(
            f'offered QoS profiles of {topic} must be a YAML list of mappings, got {value!r}'
        )
    return value


class BagWriter:
    """Write a rosbag2 (Jazzy, metadata version 9) MCAP bag folder.

    Usage::

        with BagWriter('out/run1') as bag:
            bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
            bag.write('/joint_states', cdr_bytes, log_time_ns)
            bag.flush()   # now everything so far survives a SIGKILL

    ``data`` passed to :meth:`write` must be the exact CDR bytes of the message
    (e.g. what a ``raw=True`` subscription delivers), including the 4-byte
    encapsulation header.

    ``metadata.yaml`` exists from the start (no messages, the MCAP file listed) and is
    rewritten by every :meth:`flush`, so a killed writer leaves a bag that says what it
    held at its last flush, and whose complete chunks can be read (and reindexed).

    Raises
    ------
    BagError
        ``bag_dir`` exists and is not an empty folder, or cannot be created or written
        (under a file, in a read-only place): one line naming the path and the reason.
    ValueError
        A bad option (compression, file name, the reserved ``messages_lost`` label).
    """

    def __init__(
        self,
        bag_dir: PathLike,
        *,
        storage_filename: Optional[str] = None,
        chunk_compression: str = 'none',
        chunk_size: int = 1024 * 1024,
        custom_data: Optional[dict[str, str]] = None,
    ) -> None:
        self._closed = True  # until the file is open: close() and __del__ do nothing
        self.path = Path(bag_dir)
        labels = {str(k): str(v) for k, v in (custom_data or {}).items()}
        if MESSAGES_LOST_KEY in labels:
            raise ValueError(
                f'custom_data key {MESSAGES_LOST_KEY!r} is reserved: the bag '
                'writes it from set_lost()'
            )
        self.custom_data = labels or None
        if chunk_compression not in _COMPRESSION:
            raise ValueError(
                f'chunk_compression must be one of none, zstd, lz4; got {chunk_compression!r}'
            )
        name = storage_filename or f'{self.path.name}_0.mcap'
        if not name.endswith('.mcap'):
            name += '.mcap'
        if os.sep in name or (os.altsep and os.altsep in name):
            raise ValueError(f'storage_filename must be a bare file name, got {name!r}')
        self.storage_filename = name
        self.mcap_path = self.path / name
        self._compression_name = 'none' if chunk_compression in ('', 'none') else chunk_compression
        try:
            if self.path.exists():
                if not self.path.is_dir():
                    raise BagError(
                        f'{self.path}: cannot create bag: path exists and is not a folder'
                    )
                if any(self.path.iterdir()):
                    raise BagError(
                        f'{self.path}: cannot create bag: folder already exists and is not '
                        'empty (choose a new bag_dir or remove the old bag)'
                    )
            self.path.mkdir(parents=True, exist_ok=True)
            self._stream = open(self.mcap_path, 'wb')
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create bag: {os_error_reason(exc)}') from None
        try:
            self._writer = Writer(
                self._stream,
                chunk_size=chunk_size,
                compression=_COMPRESSION[chunk_compression],
                index_types=IndexType.ALL,
                repeat_channels=True,
                repeat_schemas=True,
                use_chunking=True,
                use_statistics=True,
                use_summary_offsets=True,
                enable_crcs=True,
            )
            self._writer.start(profile='ros2', library='aeropend_msgs_util.bag (mcap-python)')
            self._stream.flush()  # the magic and header on disk: a readable (empty) MCAP
        except BaseException as exc:
            self._stream.close()
            if isinstance(exc, OSError):
                raise BagError(f'{self.mcap_path}: cannot write: {os_error_reason(exc)}') from None
            raise
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _TopicInfo] = {}
        self._min_time: Optional[int] = None
        self._max_time: Optional[int] = None
        self._count = 0
        self._closed = False
        try:
            self._write_metadata_yaml(self.metadata())
        except BagError:
            self._closed = True
            self._stream.close()
            raise

    # -- properties ---------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def message_count(self) -> int:
        return self._count

    @property
    def topics(self) -> dict[str, str]:
        return {t.name: t.type_name for t in self._topics.values()}

    @property
    def message_counts(self) -> dict[str, int]:
        """``{topic: messages written}`` for every topic added."""
        return {t.name: t.count for t in self._topics.values()}

    # -- API ----------------------------------------------------------------------------
    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profiles_yaml: str = '',
        type_description_hash: str = '',
        definition: Optional[str] = None,
    ) -> None:
        """Declare a topic (absolute name) with its message type (``pkg/msg/Type``).

        Parameters
        ----------
        name : str
            Absolute topic name. Adding the same topic twice with the same type is a no-op.
        type_name : str
            ``pkg/msg/Type``.
        qos_profiles_yaml : str
            The offered QoS of the publishers as rosbag2 v9 serializes it (a YAML list of
            profiles); stored verbatim in the MCAP channel and as a list in metadata.yaml.
        type_description_hash : str
            ``RIHS01_...`` of the type, stored as the channel's ``topic_type_hash``.
        definition : str, optional
            The ``ros2msg`` schema text to store; by default :func:`message_definition`
            of the type (reindexing passes the text the old file held).
        """
        self._check_open()
        if not name.startswith('/'):
            raise ValueError(f'topic name must be absolute, got {name!r}')
        existing = self._topics.get(name)
        if existing is not None:
            if existing.type_name != type_name:
                raise BagError(
                    f'{self.mcap_path}: topic {name} already recorded as {existing.type_name}, '
                    f'cannot add it again as {type_name}'
                )
            return
        _split_type(type_name)
        qos_list = _parse_qos_yaml(name, qos_profiles_yaml)
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            text = message_definition(type_name) if definition is None else definition
            schema_id = self._writer.register_schema(
                name=type_name, encoding='ros2msg', data=text.encode('utf-8')
            )
            self._schemas[type_name] = schema_id
        channel_id = self._writer.register_channel(
            topic=name,
            message_encoding='cdr',
            schema_id=schema_id,
            metadata={
                'offered_qos_profiles': qos_profiles_yaml or '',
                'topic_type_hash': type_description_hash or '',
            },
        )
        self._topics[name] = _TopicInfo(
            name,
            type_name,
            channel_id,
            qos_profiles_yaml or '',
            qos_list,
            type_description_hash or '',
        )

    def write(
        self,
        topic: str,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: Optional[int] = None,
        sequence: Optional[int] = None,
    ) -> None:
        """Append one serialized (CDR) message received at ``log_time_ns``.

        ``sequence`` defaults to a per-topic counter from 1; reindexing keeps the old one.
        """
        self._check_open()
        info = self._topics.get(topic)
        if info is None:
            raise BagError(f'{self.mcap_path}: topic {topic} was not added before writing')
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise ValueError(f'log_time_ns must be >= 0, got {log_time_ns}')
        publish = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        info.sequence += 1
        seq = info.sequence if sequence is None else int(sequence)
        self._writer.add_message(
            channel_id=info.channel_id,
            log_time=log_time_ns,
            data=bytes(data),
            publish_time=max(publish, 0),
            sequence=seq & 0xFFFFFFFF,
        )
        info.count += 1
        self._count += 1
        if self._min_time is None or log_time_ns < self._min_time:
            self._min_time = log_time_ns
        if self._max_time is None or log_time_ns > self._max_time:
            self._max_time = log_time_ns

    def set_lost(self, topic: str, count: int) -> None:
        """Declare how many messages of ``topic`` the recorder knows it lost (in total).

        The counts of every topic (0 for those never declared) are written to the
        ``messages_lost`` custom data of metadata.yaml at the next :meth:`flush` and at
        :meth:`close` (also into the MCAP's ``rosbag2`` metadata record), as a JSON object
        string; :meth:`BagReader.lost_counts` reads them back.

        Parameters
        ----------
        topic : str
            A topic added with :meth:`add_topic`.
        count : int
            The absolute number lost so far (>= 0); it replaces the previous value.
        """
        self._check_open()
        info = self._topics.get(topic)
        if info is None:
            raise BagError(
                f'{self.mcap_path}: cannot set lost messages of {topic}: topic was not added'
            )
        if isinstance(count, bool) or not isinstance(count, numbers.Integral) or count < 0:
            raise ValueError(
                f'lost message count of {topic} must be an integer >= 0, got {count!r}'
            )
        info.lost = int(count)

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping for the messages written so far."""
        start = self._min_time if self._min_time is not None else 0
        duration = (self._max_time - self._min_time) if self._count else 0
        custom = dict(self.custom_data or {})
        custom[MESSAGES_LOST_KEY] = json.dumps({t.name: t.lost for t in self._topics.values()})
        return {
            'version': BAG_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._count,
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': t.name,
                        'type': t.type_name,
                        'serialization_format': 'cdr',
                        'offered_qos_profiles': t.qos_list,
                        'type_description_hash': t.type_hash,
                    },
                    'message_count': t.count,
                }
                for t in self._topics.values()
            ],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.storage_filename],
            'files': [
                {
                    'path': self.storage_filename,
                    'starting_time': {'nanoseconds_since_epoch': start},
                    'duration': {'nanoseconds': duration},
                    'message_count': self._count,
                },
            ],
            'custom_data': custom,
            'ros_distro': ROS_DISTRO,
        }

    def flush(self, metadata: bool = True) -> None:
        """Make everything written so far survive a crash of this process.

        Ends the current MCAP chunk (so it lies complete on disk, indexes after it),
        flushes the stream to the operating system (no fsync: a killed process loses
        nothing the kernel has) and, with ``metadata``, rewrites metadata.yaml atomically
        with the current counts. A chunk per flush costs a little space (each has its own
        index records); ending a chunk costs about 1 µs per message in it, and rendering
        metadata.yaml about 3 ms, so a recorder sharing its process with a 1 kHz loop ends
        small chunks often and rewrites metadata.yaml seldom (see the recorder node).
        """
        self._check_open()
        try:
            # mcap's public Writer.flush (1.6.0): finalizes the open chunk, writes it and
            # its message indexes, flushes the stream; a chunk without messages is not
            # written. tests/test_bag.py checks the chunk is on disk after it.
            self._writer.flush()
        except OSError as exc:
            raise BagError(f'{self.mcap_path}: cannot write: {os_error_reason(exc)}') from None
        if metadata:
            self._write_metadata_yaml(self.metadata(), interim=True)

    def close(self) -> None:
        """Finish the MCAP (summary, indexes, statistics) and write metadata.yaml. Idempotent."""
        if self._closed:
            return
        self._closed = True
        info = self.metadata()
        try:
            try:
                self._writer.add_metadata(
                    'rosbag2', {'serialized_metadata': yaml.safe_dump(info, sort_keys=False)}
                )
                self._writer.finish()
            finally:
                self._stream.close()
        except OSError as exc:
            raise BagError(f'{self.mcap_path}: cannot write: {os_error_reason(exc)}') from None
        self._write_metadata_yaml(info)

    def abandon(self) -> None:
        """Stop without finishing (a write failed, say on a full disk: finishing would
        fail too): the file keeps its complete chunks, an unfinished bag that every
        reader reads as such and ``reindex`` finishes. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._stream.close()
        except OSError:
            pass  # (what Python still buffered: the part after the last complete chunk)

    def _write_metadata_yaml(self, info: dict, interim: bool = False) -> None:
        """metadata.yaml, replaced atomically: a reader never sees half of it.

        ``interim`` (the rewrites while recording): JSON, which is YAML too (flow style)
        and which the json module writes in C, 0.1 ms where PyYAML's representer takes 3 to
        7, in a recorder that may share its process with a 1 kHz loop. The final one, at
        close, is block-style YAML as rosbag2 writes it."""
        document = {'rosbag2_bagfile_information': info}
        if interim:
            text = json.dumps(document, indent=1) + '\n'
        else:
            text = yaml.dump(
                document, Dumper=_SAFE_DUMPER, sort_keys=False, default_flow_style=False
            )
        tmp = self.path / 'metadata.yaml.tmp'
        try:
            tmp.write_text(text, encoding='utf-8')
            os.replace(tmp, self.path / 'metadata.yaml')
        except OSError as exc:
            raise BagError(
                f'{self.path / "metadata.yaml"}: cannot write: {os_error_reason(exc)}'
            ) from None

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'{self.mcap_path}: bag is already closed')

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # best effort: never leave a bag without a summary
        try:
            if not self._closed:
                self.close()
        except Exception:
            pass


# --------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------


class BagMessage(NamedTuple):
    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


class TopicPayloads(NamedTuple):
    """Every message of one topic: raw CDR bytes and log times, in log-time order, and
    where each was in the bag (``position``: its index in file order among the messages
    read, every topic's counted alike: the order they reached the recorder, which log
    times do not keep when sim time went back)."""

    type_name: str
    log_time_ns: np.ndarray  # int64, non-decreasing
    data: list[bytes]
    position: Optional[np.ndarray] = None  # int64


class _Raw(NamedTuple):
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


class _McapFile:
    """One MCAP file: its schemas, channels and counts, from its summary or a front-to-back
    read; and its messages, always read front to back.

    Messages are read with mcap's StreamReader (not the SeekingReader's log-time merge,
    which costs 8 µs a message): a chunk's records come out only once the whole chunk was
    read and its CRC checked, so what it yields before a failure is complete. A file with
    no readable footer/summary is *unfinished* (a killed writer): it is read up to the
    first record that cannot be read, and what was left (a truncated last chunk) is said
    in :attr:`tail`. In a finished file such a record is corruption: BagError.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            with open(path, 'rb') as f:
                head = f.read(len(MCAP_MAGIC))
        except OSError as exc:
            raise BagError(f'{path}: cannot open: {os_error_reason(exc)}') from None
        if head != MCAP_MAGIC:
            raise BagError(
                f'{path}: not an MCAP file (bad magic: first bytes are {head!r}, '
                f'expected {MCAP_MAGIC!r})'
            )
        self.indexed = False
        self.unfinished = False
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.start_time: Optional[int] = None
        self.problem = ''  # why the summary was not used
        self.tail = ''  # unfinished: what was left unread at the end, and why
        summary = header = None
        try:
            with open(path, 'rb') as f:
                seeking = SeekingReader(f)
                header = seeking.get_header()
                summary = seeking.get_summary()
        except Exception as exc:  # no footer (killed writer), garbage summary...
            self.problem = f'summary unreadable: {_describe(exc)}'
            self.unfinished = True
        if header is not None and header.profile not in ('ros2', ''):
            raise BagError(f'{path}: MCAP profile is {header.profile!r}, expected "ros2"')
        if summary is not None and summary.statistics is not None:
            self.indexed = True
            self.schemas = dict(summary.schemas)
            self.channels = dict(summary.channels)
            stats = summary.statistics
            self.counts = {cid: stats.channel_message_counts.get(cid, 0) for cid in self.channels}
            self.start_time = stats.message_start_time if stats.message_count else None
        else:
            if not self.problem:
                self.problem = 'no summary section / statistics'
            self._scan()

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def _scan(self) -> None:
        """Schemas, channels and counts of a file without a usable summary."""
        counts: dict[int, int] = {}
        start = None
        for raw in self.walk(None):
            counts[raw.channel_id] = counts.get(raw.channel_id, 0) + 1
            if start is None or raw.log_time < start:
                start = raw.log_time
        self.counts = {cid: counts.get(cid, 0) for cid in self.channels}
        self.start_time = start

    def channel_ids(self, topics: Optional[set[str]]) -> Optional[set[int]]:
        if topics is None:
            return None
        return {cid for cid, ch in self.channels.items() if ch.topic in topics}

    def walk(self, channel_ids: Optional[set[int]]) -> Iterator[_Raw]:
        """Messages (of ``channel_ids``, None = all) in file order; schemas and channels
        found on the way are added to :attr:`schemas` and :attr:`channels`."""
        good_end = len(MCAP_MAGIC)  # where the last completely read record ends
        try:
            with open(self.path, 'rb') as f:
                for record in StreamReader(f, validate_crcs=True).records:
                    if isinstance(record, Message):
                        if channel_ids is None or record.channel_id in channel_ids:
                            yield _Raw(
                                record.channel_id,
                                record.sequence,
                                record.log_time,
                                record.publish_time,
                                record.data,
                            )
                    elif isinstance(record, Channel):
                        self.channels.setdefault(record.id, record)
                    elif isinstance(record, Schema):
                        self.schemas.setdefault(record.id, record)
                    elif isinstance(record, DataEnd):
                        return  # the summary section after it holds no messages
                    good_end = f.tell()
        except Exception as exc:
            if not self.unfinished:
                raise BagError(
                    f'{self.path}: truncated or corrupt MCAP file ({self.problem}; reading '
                    f'failed at byte {good_end}: {_describe(exc)})'
                ) from None
            self.tail = self._describe_tail(exc, good_end)

    def _describe_tail(self, exc: Exception, good_end: int) -> str:
        """What an unfinished file holds after its last complete record ('' if nothing)."""
        try:
            size = self.path.stat().st_size
            with open(self.path, 'rb') as f:
                f.seek(good_end)
                opcode = f.read(1)
        except OSError as exc2:
            return f'could not look at the end of the file: {os_error_reason(exc2)}'
        left = size - good_end
        if left <= 0:
            return ''
        what = 'chunk' if opcode == bytes([Opcode.CHUNK]) else 'record'
        if isinstance(exc, (EndOfFile, struct.error)):
            return f'a truncated {what} at the end ({left} bytes)'
        return (
            f'a corrupt {what} at byte {good_end} and the {left} bytes from there '
            f'({_describe(exc)})'
        )

    def unfinished_warning(self, bag: Path) -> str:
        tail = f', skipped {self.tail}' if self.tail else ''
        return (
            f'{self.path}: unfinished bag (no summary: recorder killed?): read '
            f'{self.message_count} messages from its complete chunks{tail}; '
            f'`aeropend reindex {bag}` repairs it'
        )

    def rosbag2_metadata(self) -> Optional[dict]:
        """The serialized bag metadata a finished file carries (rosbag2 metadata record)."""
        if not self.indexed:
            return None
        try:
            with open(self.path, 'rb') as f:
                for record in SeekingReader(f).iter_metadata():
                    if record.name == 'rosbag2':
                        info = yaml.safe_load(record.metadata.get('serialized_metadata', ''))
                        return info if isinstance(info, dict) else None
        except Exception as exc:
            raise BagError(
                f'{self.path}: cannot read its rosbag2 metadata record: {_describe(exc)}'
            ) from None
        return None


def _describe(exc: BaseException) -> str:
    if isinstance(exc, (EOFError, struct.error, EndOfFile)):
        detail = f': {exc}' if str(exc) else ''
        return f'unexpected end of file ({type(exc).__name__}{detail})'
    return f'{type(exc).__name__}: {exc}'


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """A YAML parser error in one line (its own text spans several, with the source)."""
    mark = getattr(exc, 'problem_mark', None)
    where = f'line {mark.line + 1}, column {mark.column + 1}: ' if mark is not None else ''
    problem = getattr(exc, 'problem', None) or type(exc).__name__
    return f'{where}{problem}'


def _load_metadata(path: Path) -> dict:
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise BagError(f'{path}: cannot read bag metadata: {os_error_reason(exc)}') from None
    except UnicodeDecodeError as exc:
        raise BagError(f'{path}: bag metadata is not UTF-8 text (byte {exc.start})') from None
    except yaml.YAMLError as exc:
        raise BagError(f'{path}: bag metadata is not valid YAML ({_yaml_problem(exc)})') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('rosbag2_bagfile_information'), dict):
        raise BagError(f'{path}: not rosbag2 metadata (no rosbag2_bagfile_information mapping)')
    return doc['rosbag2_bagfile_information']


def _parse_lost(where: str, value: Any) -> dict[str, int]:
    """The ``messages_lost`` custom data (a JSON object string) as ``{topic: count}``."""
    if value is None:
        return {}
    try:
        lost = json.loads(value) if isinstance(value, str) else value
    except json.JSONDecodeError as exc:
        raise BagError(
            f'{where}: custom_data {MESSAGES_LOST_KEY} is not JSON ({exc.msg})'
        ) from None
    if not isinstance(lost, dict) or not all(
        isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool) and v >= 0
        for k, v in lost.items()
    ):
        raise BagError(
            f'{where}: custom_data {MESSAGES_LOST_KEY} must map topics to counts '
            f'>= 0, got {value!r}'
        )
    return dict(lost)


class BagReader:
    """Read a rosbag2 MCAP bag: a bag folder (with metadata.yaml and/or .mcap files) or one
    ``.mcap`` file. Every problem is raised as :class:`BagError` naming the file.

    A bag whose writer was killed (no summary) is read from its complete chunks:
    :attr:`unfinished` is then true and :attr:`warning` says what was read and skipped.
    """

    def __init__(self, path: PathLike) -> None:
        self.path = Path(path)
        self.metadata: Optional[dict] = None
        try:
            if not self.path.exists():
                raise BagError(f'{self.path}: no such bag (path does not exist)')
            if self.path.is_dir():
                files = self._files_of_folder()
            elif self.path.is_file():
                files = [self.path]
            else:
                raise BagError(f'{self.path}: not a bag folder or an MCAP file')
        except OSError as exc:
            raise BagError(f'{self.path}: cannot read: {os_error_reason(exc)}') from None
        self._files = [_McapFile(p) for p in files]
        self._decoders = DecoderFactory()
        self._decoder_cache: dict[str, Callable[[bytes], Any]] = {}

    def _files_of_folder(self) -> list[Path]:
        meta_path = self.path / 'metadata.yaml'
        if meta_path.is_file():
            meta = _load_metadata(meta_path)
            self.metadata = meta
            storage = meta.get('storage_identifier')
            if storage != 'mcap':
                raise BagError(
                    f'{meta_path}: storage_identifier is {storage!r}; only "mcap" is supported'
                )
            rel = meta.get('relative_file_paths') or []
            if not isinstance(rel, list) or not rel:
                raise BagError(f'{meta_path}: relative_file_paths is empty or not a list')
            files = [self.path / Path(str(p)).name for p in rel]
            missing = [str(p) for p in files if not p.is_file()]
            if missing:
                raise BagError(
                    f'{meta_path}: bag file(s) listed but missing: {", ".join(missing)}'
                )
            return files
        files = sorted(p for p in self.path.glob('*.mcap') if p.is_file())
        if not files:
            raise BagError(
                f'{self.path}: not a rosbag2 bag folder (no metadata.yaml and no .mcap file)'
            )
        return files

    # -- queries ------------------------------------------------------------------------
    @property
    def files(self) -> list[Path]:
        return [f.path for f in self._files]

    @property
    def indexed(self) -> bool:
        """False if any file had to be read without its summary/index."""
        return all(f.indexed for f in self._files)

    @property
    def unfinished(self) -> bool:
        """True if a file has no summary (its writer was killed): it is read from its
        complete chunks, and ``aeropend reindex`` can repair it."""
        return any(f.unfinished for f in self._files)

    @property
    def warning(self) -> Optional[str]:
        """One line saying what was read of an unfinished bag, and how to repair it;
        None for a finished bag."""
        parts = [f.unfinished_warning(self.path) for f in self._files if f.unfinished]
        return '; '.join(parts) or None

    def topics(self) -> dict[str, str]:
        """``{topic: type_name}`` for every channel in the bag."""
        out: dict[str, str] = {}
        for f in self._files:
            for ch in f.channels.values():
                schema = f.schemas.get(ch.schema_id)
                out.setdefault(ch.topic, schema.name if schema is not None else '')
        return out

    def message_counts(self) -> dict[str, int]:
        """``{topic: message count}`` (0 for topics without messages)."""
        out: dict[str, int] = {}
        for f in self._files:
            for cid, ch in f.channels.items():
                out[ch.topic] = out.get(ch.topic, 0) + f.counts.get(cid, 0)
        return out

    @property
    def message_count(self) -> int:
        return sum(self.message_counts().values())

    def custom_data(self) -> dict[str, str]:
        """The labels of metadata.yaml's ``custom_data`` (or, without it, of the MCAP's
        rosbag2 metadata record); ``{}`` for a bag without any."""
        return self._custom()[0]

    def _custom(self) -> tuple[dict, Any]:
        if self.metadata is not None:
            custom = self.metadata.get('custom_data') or {}
            where = self.path / 'metadata.yaml'
        else:
            custom, where = {}, self.path
            for f in self._files:
                info = f.rosbag2_metadata()
                if info is not None:
                    custom, where = info.get('custom_data') or {}, f.path
                    break
        if not isinstance(custom, dict):
            raise BagError(f'{where}: custom_data is not a mapping')
        return custom, where

    def lost_counts(self) -> dict[str, int]:
        """``{topic: messages the recorder declared lost}``, from the ``messages_lost``
        custom data (:meth:`custom_data`); ``{}`` for a bag that does not say."""
        custom, where = self._custom()
        return _parse_lost(str(where), custom.get(MESSAGES_LOST_KEY))

    def require_topics(self, names: Iterable[str]) -> None:
        """Raise BagError if any of ``names`` is not a topic of the bag."""
        have = self.topics()
        missing = [n for n in names if n not in have]
        if missing:
            raise BagError(
                f'{self.path}: bag lacks required topic(s) {", ".join(missing)} '
                f'(it has: {", ".join(sorted(have)) or "none"})'
            )

    def require_ros2(self, topics: Optional[Iterable[str]] = None) -> None:
        """Raise BagError unless every topic (of ``topics``, default all) carries CDR
        messages with a ``ros2msg`` schema named ``pkg/msg/Type``."""
        wanted = None if topics is None else set(topics)
        for f in self._files:
            for ch in f.channels.values():
                if wanted is not None and ch.topic not in wanted:
                    continue
                schema = f.schemas.get(ch.schema_id)
                encoding = schema.encoding if schema is not None else None
                if ch.message_encoding != 'cdr' or encoding != 'ros2msg':
                    raise BagError(
                        f'{f.path}: topic {ch.topic} is not ROS 2 data (message encoding '
                        f'{ch.message_encoding!r}, schema encoding {encoding!r}; expected '
                        f'cdr messages with a ros2msg schema)'
                    )
                if len(schema.name.split('/')) != 3 or schema.name.split('/')[1] != 'msg':
                    raise BagError(
                        f'{f.path}: topic {ch.topic} has schema {schema.name!r}, '
                        'not a ROS 2 message type name (pkg/msg/Type)'
                    )

    def start_time_ns(self) -> Optional[int]:
        """Log time of the bag's first message on any topic (rosbag2's ``starting_time``),
        or None for a bag without messages."""
        starts = [f.start_time for f in self._files if f.start_time is not None]
        return min(starts) if starts else None

    # -- iteration ----------------------------------------------------------------------
    def _raw(self, topics) -> Iterator[tuple[_McapFile, _Raw]]:
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(topics) if topics is not None else None
        for f in self._files:
            ids = f.channel_ids(wanted)
            if ids is None or ids:
                for raw in f.walk(ids):
                    yield f, raw

    def messages(self, topics: Optional[Iterable[str]] = None) -> Iterator[BagMessage]:
        """Yield ``(topic, type_name, log_time_ns, publish_time_ns, data)`` in log-time
        order (messages of equal log time in the order they were written)."""
        items = []
        for f, raw in self._raw(topics):
            channel = f.channels[raw.channel_id]
            schema = f.schemas.get(channel.schema_id)
            items.append(
                BagMessage(
                    channel.topic,
                    schema.name if schema is not None else '',
                    raw.log_time,
                    raw.publish_time,
                    raw.data,
                )
            )
        items.sort(key=lambda m: m.log_time_ns)  # stable: ties keep the written order
        yield from items

    def payloads(self, topics: Optional[Iterable[str]] = None) -> dict[str, TopicPayloads]:
        """Every message of each topic (of ``topics``, default all) as raw CDR bytes with
        log times, in log-time order: the fast path for decoding a whole topic at once."""
        times: dict[str, list[int]] = {}
        datas: dict[str, list[bytes]] = {}
        places: dict[str, list[int]] = {}
        types = self.topics()
        for name in types if topics is None else [topics] if isinstance(topics, str) else topics:
            if name in types:
                times[name], datas[name], places[name] = [], [], []
        n = 0
        for f in self._files:
            topic_of = {cid: ch.topic for cid, ch in f.channels.items() if ch.topic in times}
            if not topic_of:
                continue
            for raw in f.walk(set(topic_of)):
                topic = topic_of[raw.channel_id]
                times[topic].append(raw.log_time)
                datas[topic].append(raw.data)
                places[topic].append(n)
                n += 1
        out = {}
        for topic, t in times.items():
            log_times = np.asarray(t, dtype=np.int64)
            position = np.asarray(places[topic], dtype=np.int64)
            data = datas[topic]
            if np.any(np.diff(log_times) < 0):
                order = np.argsort(log_times, kind='stable')
                log_times, data = log_times[order], [data[i] for i in order]
                position = position[order]
            out[topic] = TopicPayloads(types[topic], log_times, data, position)
        return out

    def decoder_for(self, topic: str) -> Callable[[bytes], Any]:
        """mcap_ros2's decoder (CDR bytes -> object with attributes) for a topic's type,
        built from the bag's embedded ros2msg schema."""
        decoder = self._decoder_cache.get(topic)
        if decoder is not None:
            return decoder
        self.require_ros2([topic])
        for f in self._files:
            channel = next((ch for ch in f.channels.values() if ch.topic == topic), None)
            if channel is None:
                continue
            schema = f.schemas.get(channel.schema_id)
            try:
                decoder = self._decoders.decoder_for(channel.message_encoding, schema)
            except Exception as exc:
                raise BagError(
                    f'{f.path}: cannot build a decoder for {topic} '
                    f'({schema.name if schema else "no schema"}): {exc}'
                ) from None
            self._decoder_cache[topic] = decoder
            return decoder
        raise BagError(f'{self.path}: no topic {topic}')

    def decoded(self, topics: Optional[Iterable[str]] = None) -> Iterator[tuple[str, int, Any]]:
        """Yield ``(topic, log_time_ns, message)`` with messages decoded from the embedded
        ros2msg schema by mcap_ros2 (dynamic objects with attributes)."""
        for message in self.messages(topics):
            decoder = self.decoder_for(message.topic)
            try:
                value = decoder(message.data)
            except Exception as exc:
                raise BagError(
                    f'{self.path}: cannot decode a message on {message.topic} at '
                    f'{message.log_time_ns} ns: {type(exc).__name__}: {exc}'
                ) from None
            yield message.topic, message.log_time_ns, value

    def close(self) -> None:
        """Nothing is held open between calls; present for symmetry."""

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f'BagReader({str(self.path)!r}, topics={self.topics()!r})'


# --------------------------------------------------------------------------------------
# Reindex
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ReindexReport:
    """What :func:`reindex` did to a bag."""

    path: Path
    already_indexed: bool
    kept: dict[str, int]  # messages per topic in the rebuilt file
    dropped: str  # what was not kept ('' when nothing)

    def __str__(self) -> str:
        if self.already_indexed:
            return f'{self.path}: already indexed, left as it is'
        per_topic = ', '.join(f'{t} {n}' for t, n in self.kept.items()) or 'no topics'
        dropped = self.dropped or 'nothing'
        return (
            f'{self.path}: reindexed: kept {sum(self.kept.values())} messages '
            f'({per_topic}); dropped {dropped}'
        )


def reindex(bag: PathLike) -> ReindexReport:
    """Rebuild the summary, indexes, statistics and metadata.yaml of an unfinished bag.

    As ``ros2 bag reindex``: the complete chunks of the bag's MCAP file are rewritten
    into a temporary MCAP inside the bag folder, which then atomically replaces the
    original (and metadata.yaml after it). Every complete message is kept with its log
    and publish times and sequence number, every channel with its metadata
    (``offered_qos_profiles``, ``topic_type_hash``), every schema with its text, and the
    ``custom_data`` of the old metadata.yaml if it is readable (its ``messages_lost``
    too). Topics the old metadata.yaml lists but the file never got to hold are kept,
    empty, when their message definition is installed. A finished bag is left as it is.

    Parameters
    ----------
    bag : path
        A bag folder holding one MCAP file (what :class:`BagWriter` writes), or one
        ``.mcap`` file (rebuilt alone: no metadata.yaml is written).

    Returns
    -------
    ReindexReport
        What was kept and dropped; ``str()`` of it is a one-line report.

    Raises
    ------
    BagError
        Not a bag, several MCAP files, not cdr/ros2msg data, or not writable.
    """
    path = Path(bag)
    meta, meta_path, dropped = None, None, []
    if path.is_file():
        folder, files = path.parent, [path]
    elif path.is_dir():
        folder, meta_path = path, path / 'metadata.yaml'
        if meta_path.is_file():
            try:
                meta = _load_metadata(meta_path)
            except BagError as exc:
                dropped.append(f'the unreadable metadata.yaml ({exc})')
        listed = [
            folder / Path(str(p)).name for p in (meta or {}).get('relative_file_paths') or []
        ]
        files = [p for p in listed if p.is_file()] or sorted(
            p for p in folder.glob('*.mcap') if p.is_file()
        )
        if len(files) != 1:
            raise BagError(
                f'{folder}: reindex needs exactly one .mcap file in the bag, found {len(files)}'
            )
    else:
        raise BagError(f'{path}: no such bag folder or .mcap file')
    source = _McapFile(files[0])
    if not source.unfinished:
        return ReindexReport(path, True, {}, '')
    messages = list(source.walk(None))  # fills source.channels/schemas on the way
    if source.tail:
        dropped.append(source.tail)
    custom = dict((meta or {}).get('custom_data') or {})
    lost = _parse_lost(str(meta_path), custom.pop(MESSAGES_LOST_KEY, None))
    # in the bag's folder, so the replacement below is a rename on one file system
    tmp_dir = folder / f'.{files[0].name}.reindex.tmp'
    shutil.rmtree(tmp_dir, ignore_errors=True)  # left over from a reindex that was killed
    try:
        writer = BagWriter(tmp_dir, storage_filename=files[0].name, custom_data=custom)
        try:
            topic_of = {}
            for cid, channel in sorted(source.channels.items()):
                schema = source.schemas.get(channel.schema_id)
                if (
                    channel.message_encoding != 'cdr'
                    or schema is None
                    or schema.encoding != 'ros2msg'
                ):
                    raise BagError(
                        f'{files[0]}: topic {channel.topic} is not cdr/ros2msg '
                        'data; reindex handles ROS 2 bags only'
                    )
                writer.add_topic(
                    channel.topic,
                    schema.name,
                    channel.metadata.get('offered_qos_profiles', ''),
                    channel.metadata.get('topic_type_hash', ''),
                    definition=schema.data.decode('utf-8'),
                )
                topic_of[cid] = channel.topic
            _add_listed_empty_topics(writer, meta, dropped)
            for raw in messages:
                writer.write(
                    topic_of[raw.channel_id],
                    raw.data,
                    raw.log_time,
                    raw.publish_time,
                    sequence=raw.sequence,
                )
            for topic, count in lost.items():
                if topic in writer.topics:
                    writer.set_lost(topic, count)
            kept = writer.message_counts
        finally:
            writer.close()
        os.replace(tmp_dir / files[0].name, files[0])
        if meta_path is not None:
            os.replace(tmp_dir / 'metadata.yaml', meta_path)
            # a writer killed while replacing metadata.yaml leaves its temporary file
            (folder / 'metadata.yaml.tmp').unlink(missing_ok=True)
    except OSError as exc:
        raise BagError(f'{folder}: cannot reindex: {os_error_text(exc)}') from None
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return ReindexReport(path, False, kept, '; '.join(dropped))


def _add_listed_empty_topics(writer: BagWriter, meta: Optional[dict], dropped: list) -> None:
    """Topics an old metadata.yaml lists that the MCAP never got a channel of (added, but
    killed before their first message was flushed): kept, empty, if their type is known."""
    for entry in (meta or {}).get('topics_with_message_count') or []:
        topic_meta = entry.get('topic_metadata') if isinstance(entry, dict) else None
        if not isinstance(topic_meta, dict) or topic_meta.get('name') in writer.topics:
            continue
        name, type_name = topic_meta.get('name'), topic_meta.get('type')
        qos = topic_meta.get('offered_qos_profiles') or []
        try:
            writer.add_topic(
                str(name),
                str(type_name),
                yaml.safe_dump(qos, sort_keys=False) if qos else '',
                str(topic_meta.get('type_description_hash') or ''),
            )
        except (ValueError, MessageDefinitionNotFound) as exc:
            dropped.append(f'topic {name} of metadata.yaml ({exc})')
