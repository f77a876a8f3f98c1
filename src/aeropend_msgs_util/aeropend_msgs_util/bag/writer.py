"""The bag writer: a rosbag2 (Jazzy) MCAP bag folder, as ``ros2 bag record -s mcap`` writes.

Chunked and uncompressed (rosbag2's default for MCAP), with message and chunk indexes,
statistics, the summary and a ``rosbag2`` metadata record; ``metadata.yaml`` from the
start, rewritten at every flush, so that a killed writer leaves a readable bag.
"""

from __future__ import annotations

import json
import numbers
import os
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, IndexType, Writer

from ..oserrors import os_error_reason
from .definitions import message_definition, split_type
from .errors import BagError
from .metadata import (
    BAG_VERSION,
    MESSAGES_LOST_KEY,
    ROS_DISTRO,
    parse_qos_yaml,
    write_metadata_yaml,
)

_COMPRESSION = {
    'none': CompressionType.NONE,
    '': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}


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
        bag_dir: str | os.PathLike[str],
        *,
        storage_filename: str | None = None,
        chunk_compression: str = 'none',
        chunk_size: int = 1024 * 1024,
        custom_data: dict[str, str] | None = None,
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
        self._min_time: int | None = None
        self._max_time: int | None = None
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
        """True once :meth:`close` ran (or the file never opened)."""
        return self._closed

    @property
    def message_count(self) -> int:
        """The number of messages written so far, every topic's counted."""
        return self._count

    @property
    def topics(self) -> dict[str, str]:
        """``{topic: type_name}`` for every topic added."""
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
        definition: str | None = None,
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
        split_type(type_name)
        qos_list = parse_qos_yaml(name, qos_profiles_yaml)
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
        publish_time_ns: int | None = None,
        sequence: int | None = None,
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
        """Return the ``rosbag2_bagfile_information`` mapping of the messages so far."""
        start = self._min_time if self._min_time is not None else 0
        # (both are set by the first message, so by any count above 0)
        if self._min_time is not None and self._max_time is not None:
            duration = self._max_time - self._min_time
        else:
            duration = 0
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
        with the current counts. Ending a chunk is cheap and rewriting metadata.yaml is
        not, so a recorder beside a 1 kHz loop ends small chunks often and rewrites
        metadata.yaml seldom (see the recorder node; figures in docs/notes/bag-storage.md).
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
        """Stop without finishing, as after a failed write (say on a full disk).

        Finishing would fail too: the file keeps its complete chunks, an unfinished bag
        that every reader reads as such and ``reindex`` finishes. Idempotent.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._stream.close()
        except OSError:
            pass  # (what Python still buffered: the part after the last complete chunk)

    def _write_metadata_yaml(self, info: dict, interim: bool = False) -> None:
        write_metadata_yaml(self.path, info, interim)

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'{self.mcap_path}: bag is already closed')

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # best effort: never leave a bag without a summary
        try:
            if not self._closed:
                self.close()
        except Exception:
            pass
