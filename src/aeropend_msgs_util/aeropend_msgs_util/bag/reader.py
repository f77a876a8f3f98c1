"""The bag reader: a rosbag2 MCAP bag folder or one ``.mcap`` file, as raw CDR or decoded.

A bag whose writer was killed (no summary) is read from its complete chunks and says so
(:attr:`BagReader.warning`); every problem is one :class:`BagError` line naming the file.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from mcap_ros2.decoder import DecoderFactory

from ..oserrors import os_error_reason
from .errors import BagError
from .integrity import (
    PLANNED_DURATION_KEY,
    REPAIRED_KEY,
    parse_planned_duration,
    parse_repaired,
    repaired_warning,
    short_warning,
)
from .metadata import MESSAGES_LOST_KEY, load_metadata, parse_lost
from .scan import McapFile, RawMessage


class BagMessage(NamedTuple):
    """One message as stored: its topic, type, log and publish times and raw CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


class TopicPayloads(NamedTuple):
    """Every message of one topic: raw CDR bytes and log times, in log-time order.

    ``position`` says where each was in the bag: its index in file order among the
    messages read, every topic's counted alike. That is the order they reached the
    recorder, which log times do not keep when sim time went back.
    """

    type_name: str
    log_time_ns: np.ndarray  # int64, non-decreasing
    data: list[bytes]
    position: np.ndarray | None = None  # int64


class BagReader:
    """Read a rosbag2 MCAP bag: a bag folder or one ``.mcap`` file.

    A folder holds metadata.yaml and/or .mcap files. Every problem is raised as
    :class:`BagError` naming the file.

    A bag whose writer was killed (no summary) is read from its complete chunks:
    :attr:`unfinished` is then true and :attr:`warning` says what was read and skipped.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.metadata: dict | None = None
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
        self._files = [McapFile(p) for p in files]
        self._decoders = DecoderFactory()
        self._decoder_cache: dict[str, Callable[[bytes], Any]] = {}

    def _files_of_folder(self) -> list[Path]:
        meta_path = self.path / 'metadata.yaml'
        if meta_path.is_file():
            meta = load_metadata(meta_path)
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
        """The bag's ``.mcap`` files, in the order they are read."""
        return [f.path for f in self._files]

    @property
    def indexed(self) -> bool:
        """False if any file had to be read without its summary/index."""
        return all(f.indexed for f in self._files)

    @property
    def unfinished(self) -> bool:
        """True if a file has no summary (its writer was killed).

        Such a file is read from its complete chunks, and ``aeropend reindex`` can repair
        it.
        """
        return any(f.unfinished for f in self._files)

    @property
    def warning(self) -> str | None:
        """One line saying why the bag is not a whole run; None for a whole one.

        What was read of an unfinished bag and how to repair it; that a bag was repaired
        (when, and what was cut); that it ends before its planned duration
        (:mod:`.integrity`).
        """
        parts = [f.unfinished_warning(self.path) for f in self._files if f.unfinished]
        return '; '.join(parts + self.integrity_warnings()) or None

    def repaired(self) -> dict | None:
        """Return what reindex recorded when it repaired the bag (None: not repaired)."""
        custom, where = self._custom()
        return parse_repaired(str(where), custom.get(REPAIRED_KEY))

    def planned_duration_s(self) -> float | None:
        """Return the run's planned duration (s of sim time) from its metadata, or None."""
        custom, where = self._custom()
        return parse_planned_duration(str(where), custom.get(PLANNED_DURATION_KEY))

    def integrity_warnings(self) -> list[str]:
        """One line each: the bag was repaired; it ends before its planned duration."""
        out = []
        record = self.repaired()
        if record is not None:
            out.append(repaired_warning(self.path, record))
        planned = self.planned_duration_s()
        short = None if planned is None else short_warning(self.path, planned, self.end_time_ns())
        if short is not None:
            out.append(short)
        return out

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
        """The number of messages in the bag, every topic's counted."""
        return sum(self.message_counts().values())

    def custom_data(self) -> dict[str, str]:
        """Return the labels of metadata.yaml's ``custom_data``.

        Without metadata.yaml, those of the MCAP's rosbag2 metadata record; ``{}`` for a bag
        without any.
        """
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
        """Return ``{topic: messages the recorder declared lost}``.

        From the ``messages_lost`` custom data (:meth:`custom_data`); ``{}`` for a bag that
        does not say.
        """
        custom, where = self._custom()
        return parse_lost(str(where), custom.get(MESSAGES_LOST_KEY))

    def require_topics(self, names: Iterable[str]) -> None:
        """Raise BagError if any of ``names`` is not a topic of the bag."""
        have = self.topics()
        missing = [n for n in names if n not in have]
        if missing:
            raise BagError(
                f'{self.path}: bag lacks required topic(s) {", ".join(missing)} '
                f'(it has: {", ".join(sorted(have)) or "none"})'
            )

    def require_ros2(self, topics: Iterable[str] | None = None) -> None:
        """Raise BagError unless every topic carries CDR with a ``pkg/msg/Type`` schema.

        ``topics`` default to all. A schema must be ``ros2msg`` and named ``pkg/msg/Type``.
        """
        wanted = None if topics is None else set(topics)
        for f in self._files:
            for ch in f.channels.values():
                if wanted is not None and ch.topic not in wanted:
                    continue
                schema = f.schemas.get(ch.schema_id)
                if ch.message_encoding != 'cdr' or schema is None or schema.encoding != 'ros2msg':
                    encoding = schema.encoding if schema is not None else None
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

    def start_time_ns(self) -> int | None:
        """Return the log time of the bag's first message on any topic.

        That is rosbag2's ``starting_time``; None for a bag without messages.
        """
        starts = [f.start_time for f in self._files if f.start_time is not None]
        return min(starts) if starts else None

    def end_time_ns(self) -> int | None:
        """Return the log time of the bag's last message on any topic (None: no messages)."""
        ends = [f.end_time for f in self._files if f.end_time is not None]
        return max(ends) if ends else None

    # -- iteration ----------------------------------------------------------------------
    def _raw(self, topics) -> Iterator[tuple[McapFile, RawMessage]]:
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(topics) if topics is not None else None
        for f in self._files:
            ids = f.channel_ids(wanted)
            if ids is None or ids:
                for raw in f.walk(ids):
                    yield f, raw

    def messages(
        self, topics: Iterable[str] | None = None, recorded_order: bool = False
    ) -> Iterator[BagMessage]:
        """Yield every message (of ``topics``, default all) as a :class:`BagMessage`.

        In log-time order, messages of equal log time in the order they were written; or,
        with ``recorded_order``, in the order they were written (which a sim-time
        recorder's log times do not keep when a plant restarted: they went back too).
        """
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
        if not recorded_order:
            items.sort(key=lambda m: m.log_time_ns)  # stable: ties keep the written order
        yield from items

    def payloads(self, topics: Iterable[str] | None = None) -> dict[str, TopicPayloads]:
        """Return every message of each topic as raw CDR bytes with log times.

        ``topics`` default to all; each topic's messages in log-time order. The fast path
        for decoding a whole topic at once.
        """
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
        """Return mcap_ros2's decoder (CDR bytes -> object) for a topic's type.

        Built from the bag's embedded ros2msg schema; the objects have attributes.
        """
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
                built = self._decoders.decoder_for(channel.message_encoding, schema)
            except Exception as exc:
                raise BagError(
                    f'{f.path}: cannot build a decoder for {topic} '
                    f'({schema.name if schema else "no schema"}): {exc}'
                ) from None
            if built is None:  # (None is for a non-CDR or schemaless topic: refused above)
                raise BagError(f'{f.path}: no decoder for {topic}: not CDR with a ros2msg schema')
            self._decoder_cache[topic] = built
            return built
        raise BagError(f'{self.path}: no topic {topic}')

    def decoded(
        self, topics: Iterable[str] | None = None, recorded_order: bool = False
    ) -> Iterator[tuple[str, int, Any]]:
        """Yield ``(topic, log_time_ns, message)``, each message decoded.

        Decoded from the embedded ros2msg schema by mcap_ros2 (dynamic objects with
        attributes); in the order of :meth:`messages`.
        """
        for message in self.messages(topics, recorded_order):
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

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f'BagReader({str(self.path)!r}, topics={self.topics()!r})'
