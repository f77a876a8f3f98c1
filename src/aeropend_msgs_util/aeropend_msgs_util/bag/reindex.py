"""Reindex: rebuild an unfinished bag's summary, indexes and metadata (``ros2 bag reindex``)."""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..oserrors import os_error_text
from .errors import BagError, MessageDefinitionNotFound
from .integrity import REPAIRED_KEY, repaired_label
from .metadata import MESSAGES_LOST_KEY, load_metadata, parse_lost
from .scan import McapFile
from .writer import BagWriter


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


def reindex(bag: str | os.PathLike[str]) -> ReindexReport:
    """Rebuild the summary, indexes, statistics and metadata.yaml of an unfinished bag.

    As ``ros2 bag reindex``: the complete chunks of the bag's MCAP file are rewritten
    into a temporary MCAP inside the bag folder, which then atomically replaces the
    original (and metadata.yaml after it). Every complete message is kept with its log
    and publish times and sequence number, every channel with its metadata
    (``offered_qos_profiles``, ``topic_type_hash``), every schema with its text, and the
    ``custom_data`` of the old metadata.yaml if it is readable (its ``messages_lost``
    too), plus a ``repaired`` label saying when, where the last complete chunk ends and
    the bytes dropped (:mod:`.integrity`; every reader warns of it). Topics the old
    metadata.yaml lists but the file never got to hold are kept, empty, when their message
    definition is installed.

    A finished bag is checked first: every chunk's CRC and the data section's (mcap's
    ``validate_crcs``), and metadata.yaml (readable, naming the file, the file's message
    counts). All good: it is left as it is ("already indexed"). A bad metadata.yaml is
    rebuilt from the file (labelled ``repaired``, the labels the file's rosbag2 record
    keeps); a corrupt chunk is refused.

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
        Not a bag, several MCAP files, not cdr/ros2msg data, not writable, or a finished
        file that fails a CRC check or cannot be read to its end.
    """
    path = Path(bag)
    meta, meta_path, dropped = None, None, []
    if path.is_file():
        folder, files = path.parent, [path]
    elif path.is_dir():
        folder, meta_path = path, path / 'metadata.yaml'
        if meta_path.is_file():
            try:
                meta = load_metadata(meta_path)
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
    source = McapFile(files[0])
    if not source.unfinished:
        # finished: every chunk's CRC is checked (a corrupt one is refused: cutting the
        # bag there would drop the good chunks after it), and metadata.yaml too
        try:
            messages = list(source.walk(None))
        except BagError as exc:
            raise BagError(
                f'{exc}; not reindexed: the file is finished (it has its summary), and '
                'cutting it there would drop every good chunk after it: restore it from a copy'
            ) from None
        problem = dropped[0] if dropped else _metadata_problem(meta_path, meta, source)
        if not problem:
            return ReindexReport(path, True, {}, '')
        dropped[:] = [problem]
    else:
        messages = list(source.walk(None))  # fills source.channels/schemas on the way
    if source.tail:
        dropped.append(source.tail)
    if meta is None and meta_path is not None:  # the labels the file itself keeps
        meta = {'custom_data': (source.rosbag2_metadata() or {}).get('custom_data')}
    custom = dict((meta or {}).get('custom_data') or {})
    lost = parse_lost(str(meta_path), custom.pop(MESSAGES_LOST_KEY, None))
    # what was cut, kept in the bag: its readers say it is a repaired one (integrity.py)
    custom[REPAIRED_KEY] = repaired_label(
        max((raw.log_time for raw in messages), default=None),
        source.tail_bytes,
        '; '.join(dropped),
    )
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


def _metadata_problem(meta_path: Path | None, meta: dict | None, source: McapFile) -> str:
    """Say what is wrong with a finished bag's readable metadata.yaml ('' when nothing).

    It must name the MCAP file as rosbag2 does (storage ``mcap``, the file in
    ``relative_file_paths``), and give each topic the count the file's summary has.
    """
    if meta_path is None or meta is None:
        return ''  # one .mcap file, or a folder without metadata.yaml: read as it is
    storage = meta.get('storage_identifier')
    if storage != 'mcap':
        return f'the metadata.yaml whose storage_identifier is {storage!r}, not "mcap"'
    listed = meta.get('relative_file_paths')
    if not isinstance(listed, list) or [Path(str(p)).name for p in listed] != [source.path.name]:
        return (
            f'the metadata.yaml whose relative_file_paths {listed!r} are not '
            f'[{source.path.name!r}]'
        )
    have = {ch.topic: source.counts.get(cid, 0) for cid, ch in source.channels.items()}
    said = {}
    for entry in meta.get('topics_with_message_count') or []:
        topic_meta = entry.get('topic_metadata') if isinstance(entry, dict) else None
        if isinstance(topic_meta, dict):
            said[topic_meta.get('name')] = entry.get('message_count')
    wrong = [
        f'{topic} {said.get(topic)!r} (the file has {n})'
        for topic, n in sorted(have.items())
        if said.get(topic) != n
    ]
    if wrong:
        return f'the metadata.yaml whose message counts are wrong: {", ".join(wrong)}'
    return ''


def _add_listed_empty_topics(writer: BagWriter, meta: dict | None, dropped: list) -> None:
    """Keep, empty, the topics an old metadata.yaml lists that the MCAP has no channel of.

    Such a topic was added, but the writer was killed before its first message was
    flushed. It is kept if its type is known.
    """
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
