"""CSV export of a bag: one file per topic, every field flattened (ROS-free).

Columns: ``log_time_ns`` then the message's fields, nested names joined with ``.`` and
array elements numbered (``position.0``); e.g. a JointState gives ``header.stamp.sec``,
``header.stamp.nanosec``, ``header.frame_id``, ``name.0``, ``position.0``, ...
"""

from __future__ import annotations

import csv
from pathlib import Path

from .analysis import Bag, open_bag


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


def export_csv(bag: Bag, out_dir: str | Path) -> list[Path]:
    """Write ``<out_dir>/<topic with / as __>.csv`` for every topic; return the paths.

    ``bag`` is a bag path or an open BagReader. The folder is created before the bag is
    read, so a place that cannot hold it fails first (an OSError naming it).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[dict]] = {}
    reader = open_bag(bag)
    for topic in reader.topics():
        rows[topic] = []
    for topic, log_ns, msg in reader.decoded():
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
