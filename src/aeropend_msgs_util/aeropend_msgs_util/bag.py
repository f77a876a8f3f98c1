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
* ``metadata.yaml`` with the ``rosbag2_bagfile_information`` mapping, version 9.

This module deliberately does not import rclpy: it only needs ``mcap``,
``mcap_ros2`` and ``yaml`` so it can be used offline (analysis, tests, CI).
"""

from __future__ import annotations

import functools
import heapq
import os
import re
import struct
import sys
from pathlib import Path
from typing import Any, Iterable, Iterator, NamedTuple, Optional, Union

import yaml
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer
from mcap_ros2.decoder import DecoderFactory

__all__ = [
    'BAG_VERSION',
    'BagError',
    'BagMessage',
    'BagReader',
    'BagWriter',
    'MessageDefinitionNotFound',
    'message_definition',
]

#: rosbag2 metadata version written by Jazzy.
BAG_VERSION = 9
ROS_DISTRO = 'jazzy'
MCAP_MAGIC = b'\x89MCAP0\r\n'
DEFINITION_SEPARATOR = '=' * 80
PathLike = Union[str, 'os.PathLike[str]']

_PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
    'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})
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
            f'message type {type_name!r} is not of the form "pkg/msg/Type" or "pkg/Type"')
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
        f'no .msg file for {pkg}/msg/{name}; looked in: ' + ', '.join(searched))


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
# Writer
# --------------------------------------------------------------------------------------

_COMPRESSION = {
    'none': CompressionType.NONE,
    '': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}


class _TopicInfo:
    __slots__ = ('name', 'type_name', 'channel_id', 'qos_yaml', 'qos_list', 'type_hash',
                 'count', 'sequence')

    def __init__(self, name, type_name, channel_id, qos_yaml, qos_list, type_hash):
        self.name = name
        self.type_name = type_name
        self.channel_id = channel_id
        self.qos_yaml = qos_yaml
        self.qos_list = qos_list
        self.type_hash = type_hash
        self.count = 0
        self.sequence = 0


def _parse_qos_yaml(topic: str, qos_profiles_yaml: str) -> list:
    if not qos_profiles_yaml or not qos_profiles_yaml.strip():
        return []
    try:
        value = yaml.safe_load(qos_profiles_yaml)
    except yaml.YAMLError as exc:
        raise ValueError(f'offered QoS profiles of {topic} are not valid YAML: {exc}') from None
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
        raise ValueError(
            f'offered QoS profiles of {topic} must be a YAML list of mappings, got {value!r}')
    return value


class BagWriter:
    """Write a rosbag2 (Jazzy, metadata version 9) MCAP bag folder.

    Usage::

        with BagWriter('out/run1') as bag:
            bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
            bag.write('/joint_states', cdr_bytes, log_time_ns)

    ``data`` passed to :meth:`write` must be the exact CDR bytes of the message
    (e.g. what a ``raw=True`` subscription delivers), including the 4-byte
    encapsulation header.
    """

    def __init__(self, bag_dir: PathLike, *, storage_filename: Optional[str] = None,
                 chunk_compression: str = 'none', chunk_size: int = 1024 * 1024,
                 custom_data: Optional[dict[str, str]] = None) -> None:
        self.path = Path(bag_dir)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()} or None
        if self.path.exists():
            if not self.path.is_dir():
                raise BagError(f'{self.path}: cannot create bag: path exists and is not a folder')
            if any(self.path.iterdir()):
                raise BagError(
                    f'{self.path}: cannot create bag: folder already exists and is not empty '
                    '(choose a new bag_dir or remove the old bag)')
        if chunk_compression not in _COMPRESSION:
            raise ValueError(
                f'chunk_compression must be one of none, zstd, lz4; got {chunk_compression!r}')
        self.path.mkdir(parents=True, exist_ok=True)
        name = storage_filename or f'{self.path.name}_0.mcap'
        if not name.endswith('.mcap'):
            name += '.mcap'
        if os.sep in name or (os.altsep and os.altsep in name):
            raise ValueError(f'storage_filename must be a bare file name, got {name!r}')
        self.storage_filename = name
        self.mcap_path = self.path / name
        self._compression_name = 'none' if chunk_compression in ('', 'none') else chunk_compression
        self._stream = open(self.mcap_path, 'wb')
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
        except BaseException:
            self._stream.close()
            raise
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _TopicInfo] = {}
        self._min_time: Optional[int] = None
        self._max_time: Optional[int] = None
        self._count = 0
        self._closed = False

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

    # -- API ----------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, qos_profiles_yaml: str = '',
                  type_description_hash: str = '') -> None:
        """Declare a topic (absolute name) with its message type (``pkg/msg/Type``).

        ``qos_profiles_yaml`` is the offered QoS of the publishers as rosbag2 v9
        serializes it (a YAML list of profiles); it is stored verbatim in the
        MCAP channel and as a list in metadata.yaml. Adding the same topic
        twice with the same type is a no-op.
        """
        self._check_open()
        if not name.startswith('/'):
            raise ValueError(f'topic name must be absolute, got {name!r}')
        existing = self._topics.get(name)
        if existing is not None:
            if existing.type_name != type_name:
                raise BagError(
                    f'{self.mcap_path}: topic {name} already recorded as {existing.type_name}, '
                    f'cannot add it again as {type_name}')
            return
        _split_type(type_name)
        qos_list = _parse_qos_yaml(name, qos_profiles_yaml)
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            text = message_definition(type_name)
            schema_id = self._writer.register_schema(
                name=type_name, encoding='ros2msg', data=text.encode('utf-8'))
            self._schemas[type_name] = schema_id
        channel_id = self._writer.register_channel(
            topic=name, message_encoding='cdr', schema_id=schema_id,
            metadata={'offered_qos_profiles': qos_profiles_yaml or '',
                      'topic_type_hash': type_description_hash or ''})
        self._topics[name] = _TopicInfo(name, type_name, channel_id, qos_profiles_yaml or '',
                                        qos_list, type_description_hash or '')

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None) -> None:
        """Append one serialized (CDR) message received at ``log_time_ns``."""
        self._check_open()
        info = self._topics.get(topic)
        if info is None:
            raise BagError(f'{self.mcap_path}: topic {topic} was not added before writing')
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise ValueError(f'log_time_ns must be >= 0, got {log_time_ns}')
        publish = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        info.sequence += 1
        self._writer.add_message(channel_id=info.channel_id, log_time=log_time_ns,
                                 data=bytes(data), publish_time=max(publish, 0),
                                 sequence=info.sequence & 0xFFFFFFFF)
        info.count += 1
        self._count += 1
        if self._min_time is None or log_time_ns < self._min_time:
            self._min_time = log_time_ns
        if self._max_time is None or log_time_ns > self._max_time:
            self._max_time = log_time_ns

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping for the messages written so far."""
        start = self._min_time if self._min_time is not None else 0
        duration = (self._max_time - self._min_time) if self._count else 0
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
            'custom_data': self.custom_data,
            'ros_distro': ROS_DISTRO,
        }

    def close(self) -> None:
        """Finish the MCAP (summary, indexes, statistics) and write metadata.yaml. Idempotent."""
        if self._closed:
            return
        self._closed = True
        info = self.metadata()
        try:
            self._writer.add_metadata(
                'rosbag2', {'serialized_metadata': yaml.safe_dump(info, sort_keys=False)})
            self._writer.finish()
        finally:
            self._stream.close()
        text = yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False,
                              default_flow_style=False)
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(text, encoding='utf-8')
        os.replace(tmp, self.path / 'metadata.yaml')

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


class _McapFile:
    """One MCAP file: its schemas, channels and counts, indexed or from a linear scan."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            with open(path, 'rb') as f:
                head = f.read(len(MCAP_MAGIC))
        except OSError as exc:
            raise BagError(f'{path}: cannot open: {exc.strerror or exc}') from None
        if head != MCAP_MAGIC:
            raise BagError(
                f'{path}: not an MCAP file (bad magic: first bytes are {head!r}, '
                f'expected {MCAP_MAGIC!r})')
        self.indexed = False
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.problem = ''
        summary = None
        try:
            with open(path, 'rb') as f:
                seeking = SeekingReader(f)
                header = seeking.get_header()
                summary = seeking.get_summary()
        except Exception as exc:  # truncated or garbage footer/summary
            self.problem = f'summary unreadable: {_describe(exc)}'
            summary = None
            header = None
        if header is not None and header.profile not in ('ros2', ''):
            raise BagError(f'{path}: MCAP profile is {header.profile!r}, expected "ros2"')
        if summary is not None and summary.statistics is not None:
            self.indexed = True
            self.schemas = dict(summary.schemas)
            self.channels = dict(summary.channels)
            self.counts = {cid: summary.statistics.channel_message_counts.get(cid, 0)
                           for cid in self.channels}
        else:
            if not self.problem:
                self.problem = 'no summary section / chunk index'
            self._scan()

    def _scan(self) -> None:
        """Non-indexed read of the whole file; raises BagError if it cannot be read to the end."""
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        counts: dict[int, int] = {}
        try:
            with open(self.path, 'rb') as f:
                for record in StreamReader(f, validate_crcs=True).records:
                    if isinstance(record, Message):
                        counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                    elif isinstance(record, Schema):
                        schemas.setdefault(record.id, record)
                    elif isinstance(record, Channel):
                        channels.setdefault(record.id, record)
        except Exception as exc:
            raise BagError(
                f'{self.path}: truncated or corrupt MCAP file ({self.problem}; a non-indexed '
                f'read also failed: {_describe(exc)})') from None
        self.schemas, self.channels = schemas, channels
        self.counts = {cid: counts.get(cid, 0) for cid in channels}

    def iter_records(self, topics: Optional[set[str]]) -> Iterator[tuple[Optional[Schema],
                                                                          Channel, Message]]:
        """Messages in log-time order; on a mid-way failure of the indexed read,
        continue from a non-indexed read (skipping what was already yielded)."""
        yielded = 0
        if self.indexed:
            try:
                with open(self.path, 'rb') as f:
                    reader = SeekingReader(f, validate_crcs=True)
                    for item in reader.iter_messages(topics=topics, log_time_order=True):
                        yield item
                        yielded += 1
                return
            except Exception as exc:  # corrupt chunk, bad index, short read...
                first_error = f'indexed read failed after {yielded} messages: {_describe(exc)}'
        else:
            first_error = self.problem
        try:
            with open(self.path, 'rb') as f:
                linear = NonSeekingReader(f, validate_crcs=True)
                items = list(linear.iter_messages(topics=topics, log_time_order=True))
        except Exception as exc:
            raise BagError(
                f'{self.path}: truncated or corrupt MCAP file ({first_error}; a non-indexed '
                f'read also failed: {_describe(exc)})') from None
        for item in items[yielded:]:
            yield item


def _describe(exc: BaseException) -> str:
    if isinstance(exc, (EOFError, struct.error)) or type(exc).__name__ == 'EndOfFile':
        detail = f': {exc}' if str(exc) else ''
        return f'unexpected end of file ({type(exc).__name__}{detail})'
    return f'{type(exc).__name__}: {exc}'


def _load_metadata(path: Path) -> dict:
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BagError(f'{path}: cannot read bag metadata: {exc}') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('rosbag2_bagfile_information'), dict):
        raise BagError(f'{path}: not rosbag2 metadata (no rosbag2_bagfile_information mapping)')
    return doc['rosbag2_bagfile_information']


class BagReader:
    """Read a rosbag2 MCAP bag: a bag folder (with metadata.yaml and/or .mcap files) or one
    ``.mcap`` file. Every problem is raised as :class:`BagError` naming the file."""

    def __init__(self, path: PathLike) -> None:
        self.path = Path(path)
        self.metadata: Optional[dict] = None
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag (path does not exist)')
        if self.path.is_dir():
            files = self._files_of_folder()
        elif self.path.is_file():
            files = [self.path]
        else:
            raise BagError(f'{self.path}: not a bag folder or an MCAP file')
        self._files = [_McapFile(p) for p in files]
        self._decoders = DecoderFactory()

    def _files_of_folder(self) -> list[Path]:
        meta_path = self.path / 'metadata.yaml'
        if meta_path.is_file():
            meta = _load_metadata(meta_path)
            self.metadata = meta
            storage = meta.get('storage_identifier')
            if storage != 'mcap':
                raise BagError(
                    f'{meta_path}: storage_identifier is {storage!r}; only "mcap" is supported')
            rel = meta.get('relative_file_paths') or []
            if not isinstance(rel, list) or not rel:
                raise BagError(f'{meta_path}: relative_file_paths is empty or not a list')
            files = [self.path / Path(str(p)).name for p in rel]
            missing = [str(p) for p in files if not p.is_file()]
            if missing:
                raise BagError(
                    f'{meta_path}: bag file(s) listed but missing: {", ".join(missing)}')
            return files
        files = sorted(p for p in self.path.glob('*.mcap') if p.is_file())
        if not files:
            raise BagError(
                f'{self.path}: not a rosbag2 bag folder (no metadata.yaml and no .mcap file)')
        return files

    # -- queries ------------------------------------------------------------------------
    @property
    def files(self) -> list[Path]:
        return [f.path for f in self._files]

    @property
    def indexed(self) -> bool:
        """False if any file had to be read without its summary/index."""
        return all(f.indexed for f in self._files)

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

    def require_topics(self, names: Iterable[str]) -> None:
        """Raise BagError if any of ``names`` is not a topic of the bag."""
        have = self.topics()
        missing = [n for n in names if n not in have]
        if missing:
            raise BagError(
                f'{self.path}: bag lacks required topic(s) {", ".join(missing)} '
                f'(it has: {", ".join(sorted(have)) or "none"})')

    def start_time_ns(self) -> Optional[int]:
        """Log time of the bag's first message on any topic (rosbag2's ``starting_time``),
        or None for a bag without messages."""
        first = next(self.messages(), None)
        return None if first is None else first.log_time_ns

    # -- iteration ----------------------------------------------------------------------
    def _records(self, topics) -> Iterator[tuple[Optional[Schema], Channel, Message]]:
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(topics) if topics is not None else None
        streams = [f.iter_records(wanted) for f in self._files]
        if len(streams) == 1:
            yield from streams[0]
        else:
            yield from heapq.merge(*streams, key=lambda item: item[2].log_time)

    def messages(self, topics: Optional[Iterable[str]] = None) -> Iterator[BagMessage]:
        """Yield ``(topic, type_name, log_time_ns, publish_time_ns, data)`` in log-time order."""
        for schema, channel, message in self._records(topics):
            yield BagMessage(channel.topic, schema.name if schema is not None else '',
                             message.log_time, message.publish_time, bytes(message.data))

    def decoded(self, topics: Optional[Iterable[str]] = None) -> Iterator[tuple[str, int, Any]]:
        """Yield ``(topic, log_time_ns, message)`` with messages decoded from the embedded
        ros2msg schema by mcap_ros2 (dynamic objects with attributes)."""
        cache: dict[tuple[str, int], Any] = {}
        for schema, channel, message in self._records(topics):
            key = (channel.topic, channel.id)
            decoder = cache.get(key)
            if decoder is None:
                try:
                    decoder = self._decoders.decoder_for(channel.message_encoding, schema)
                except Exception as exc:
                    raise BagError(
                        f'{self.path}: cannot build a decoder for {channel.topic} '
                        f'({schema.name if schema else "no schema"}): {exc}') from None
                if decoder is None:
                    raise BagError(
                        f'{self.path}: topic {channel.topic} is not cdr/ros2msg '
                        f'(encoding {channel.message_encoding!r}, '
                        f'schema {schema.encoding if schema else None!r})')
                cache[key] = decoder
            try:
                value = decoder(message.data)
            except Exception as exc:
                raise BagError(
                    f'{self.path}: cannot decode a message on {channel.topic} at '
                    f'{message.log_time} ns: {type(exc).__name__}: {exc}') from None
            yield channel.topic, message.log_time, value

    def close(self) -> None:
        """Nothing is held open between calls; present for symmetry."""

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f'BagReader({str(self.path)!r}, topics={self.topics()!r})'
