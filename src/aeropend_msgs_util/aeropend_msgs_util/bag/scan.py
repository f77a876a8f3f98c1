"""The low-level scan of one MCAP file, finished or not.

:class:`McapFile` reads a file's schemas, channels and counts from its summary or, in a
file a killed writer left without one, from its complete chunks, and walks its messages
front to back. The reader and reindex are built on it.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import yaml
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, DataEnd, Message, Schema
from mcap.stream_reader import StreamReader

from ..oserrors import os_error_reason
from .errors import BagError, describe_error

MCAP_MAGIC = b'\x89MCAP0\r\n'


class RawMessage(NamedTuple):
    """One message as the scan reads it: its channel, sequence, times and CDR bytes."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


class McapFile:
    """One MCAP file: its schemas, channels and counts, and its messages front to back.

    The schemas, channels and counts come from the summary, or from a front-to-back read
    when there is none. Messages are read in file order with mcap's StreamReader (the
    SeekingReader's log-time merge is slower: docs/notes/bag-storage.md): a chunk's
    records come out only once the whole chunk was read and its CRC checked, so what it
    yields before a failure is complete. A file with no readable footer/summary is
    *unfinished* (a killed writer): it is read up to the first record that cannot be
    read, and what was left (a truncated last chunk) is said in :attr:`tail`. In a
    finished file such a record is corruption: BagError.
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
        self.start_time: int | None = None
        self.end_time: int | None = None  # the log time of the last message
        self.problem = ''  # why the summary was not used
        self.tail = ''  # unfinished: what was left unread at the end, and why
        self.tail_bytes = 0  # unfinished: the bytes of that tail
        summary = header = None
        try:
            with open(path, 'rb') as f:
                seeking = SeekingReader(f)
                header = seeking.get_header()
                summary = seeking.get_summary()
        except Exception as exc:  # no footer (killed writer), garbage summary...
            self.problem = f'summary unreadable: {describe_error(exc)}'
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
            self.end_time = stats.message_end_time if stats.message_count else None
        else:
            if not self.problem:
                self.problem = 'no summary section / statistics'
            self._scan()

    @property
    def message_count(self) -> int:
        """The number of messages in the file, every channel's counted."""
        return sum(self.counts.values())

    def _scan(self) -> None:
        """Schemas, channels and counts of a file without a usable summary."""
        counts: dict[int, int] = {}
        start = end = None
        for raw in self.walk(None):
            counts[raw.channel_id] = counts.get(raw.channel_id, 0) + 1
            if start is None or raw.log_time < start:
                start = raw.log_time
            if end is None or raw.log_time > end:
                end = raw.log_time
        self.counts = {cid: counts.get(cid, 0) for cid in self.channels}
        self.start_time, self.end_time = start, end

    def channel_ids(self, topics: set[str] | None) -> set[int] | None:
        """Return the ids of the channels of ``topics`` (None: all, and None back)."""
        if topics is None:
            return None
        return {cid for cid, ch in self.channels.items() if ch.topic in topics}

    def walk(self, channel_ids: set[int] | None) -> Iterator[RawMessage]:
        """Yield the messages (of ``channel_ids``, None = all) in file order.

        Schemas and channels found on the way are added to :attr:`schemas` and
        :attr:`channels`.
        """
        good_end = len(MCAP_MAGIC)  # where the last completely read record ends
        try:
            with open(self.path, 'rb') as f:
                for record in StreamReader(f, validate_crcs=True).records:
                    if isinstance(record, Message):
                        if channel_ids is None or record.channel_id in channel_ids:
                            yield RawMessage(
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
                why = f'{self.problem}; ' if self.problem else ''
                raise BagError(
                    f'{self.path}: truncated or corrupt MCAP file ({why}reading '
                    f'failed at byte {good_end}: {describe_error(exc)})'
                ) from None
            self.tail = self._describe_tail(exc, good_end)

    def _describe_tail(self, exc: Exception, good_end: int) -> str:
        """Describe what an unfinished file holds after its last complete record ('': none)."""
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
        self.tail_bytes = left
        what = 'chunk' if opcode == bytes([Opcode.CHUNK]) else 'record'
        if isinstance(exc, (EndOfFile, struct.error)):
            return f'a truncated {what} at the end ({left} bytes)'
        return (
            f'a corrupt {what} at byte {good_end} and the {left} bytes from there '
            f'({describe_error(exc)})'
        )

    def unfinished_warning(self, bag: Path) -> str:
        """Return the one-line warning for this unfinished file of the bag at ``bag``."""
        tail = f', skipped {self.tail}' if self.tail else ''
        return (
            f'{self.path}: unfinished bag (no summary: recorder killed?): read '
            f'{self.message_count} messages from its complete chunks{tail}; '
            f'`aeropend reindex {bag}` repairs it'
        )

    def rosbag2_metadata(self) -> dict | None:
        """Return the bag metadata of a finished file's rosbag2 metadata record, parsed.

        None if there is none, or the file is unfinished (it is not searched for one).
        """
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
                f'{self.path}: cannot read its rosbag2 metadata record: {describe_error(exc)}'
            ) from None
        return None
