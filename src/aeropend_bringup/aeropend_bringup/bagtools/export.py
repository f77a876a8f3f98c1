"""CSV export of a bag: one file per topic, every field flattened (ROS-free).

Columns: ``log_time_ns`` then the message's fields, nested names joined with ``.`` and
array elements numbered (``position.0``); e.g. a JointState gives ``header.stamp.sec``,
``header.stamp.nanosec``, ``header.frame_id``, ``name.0``, ``position.0``, ...
"""

from __future__ import annotations

import csv
from pathlib import Path

from aeropend_msgs_util.bag import BagError

from .analysis import Bag, load_series, open_bag


def flatten(value, prefix: str = '') -> dict:
    """Flatten a message into one column per leaf field.

    Parameters
    ----------
    value
        A deserialized message, a sequence or a scalar.
    prefix
        The column name of value itself ('' at the top).

    Returns
    -------
    dict
        Column name to value: nested names joined with ., array elements numbered.
    """
    slots = getattr(value, '__slots__', None)
    if slots:
        out = {}
        for name in slots:
            out.update(flatten(getattr(value, name), f'{prefix}{name}.'))
        return out
    if isinstance(value, (list, tuple)):
        out = {}
        for i, v in enumerate(value):
            out.update(flatten(v, f'{prefix}{i}.'))
        return out
    if isinstance(value, (bytes, bytearray)):
        value = value.hex()
    return {prefix[:-1]: value}


def export_csv(bag: Bag, out_dir: str | Path, warn=None) -> list[Path]:
    """Write ``<out_dir>/<topic with / as __>.csv`` for every topic; return the paths.

    ``bag`` is a bag path or an open BagReader. The folder is created before the bag is
    read, so a place that cannot hold it fails first (an OSError naming it). Rows are in
    log-time order; of a bag whose encoder holds several timelines (a plant restarted:
    a sim-time recorder's log times went back too, and that order would interleave the
    runs), in the order recorded, and ``warn`` gets one line naming the timelines.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[dict]] = {}
    reader = open_bag(bag)
    for topic in reader.topics():
        rows[topic] = []
    timelines = _timelines(reader)
    if timelines and warn is not None:
        warn(timelines)
    for topic, log_ns, msg in reader.decoded(recorded_order=bool(timelines)):
        rows[topic].append({'log_time_ns': log_ns, **flatten(msg)})
    paths = []
    for topic, items in rows.items():
        columns: dict[str, None] = {'log_time_ns': None}
        for item in items:
            columns.update(dict.fromkeys(item))
        path = out_dir / (topic.strip('/').replace('/', '__') + '.csv')
        with open(path, 'w', newline='') as f:
            writer = csv.DictWriter(f, fieldnames=list(columns))
            writer.writeheader()
            writer.writerows(items)
        paths.append(path)
    return paths


def _timelines(reader) -> str | None:
    """One line naming the encoder's timelines if it holds several, else None."""
    if not any(t.rsplit('/', 1)[-1] == 'encoder' for t in reader.topics()):
        return None
    try:
        series = load_series(reader)
    except BagError:
        return None  # (several encoder topics, or none: no one run to tell apart)
    if series.timelines < 2:
        return None
    return (
        f'the bag holds {series.timelines} timelines (the stamps went back: a plant '
        f'restarted or a replay looped; {"; ".join(series.timeline_spans)}): every '
        f'message exported, each CSV in the order recorded (by log time the runs would '
        f'interleave)'
    )
