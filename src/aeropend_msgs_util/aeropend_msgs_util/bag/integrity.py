"""What a bag says about its own completeness: a repair by reindex, and a run cut short.

Two ``custom_data`` labels of metadata.yaml (strings, as rosbag2 keeps them):

* ``repaired``: JSON written by :func:`~aeropend_msgs_util.bag.reindex` when it rebuilt an
  unfinished bag: when (``at``, UTC ISO 8601), the log time the last complete chunk ends
  at (``last_complete_chunk_end_ns``, None for a bag without one), the bytes of the old
  file not kept (``bytes_dropped``) and what they were (``dropped``). A repaired bag holds
  what its writer had flushed, not the run: its readers say so.
* ``planned_duration_s``: the scenario's duration (sim seconds from 0), written by the
  scenario runner. A bag whose messages end before it, by more than
  :data:`END_TOLERANCE_S`, ended early (a recorder killed, a run stopped, a plant
  restarted): its readers say so.
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from typing import Any

from .errors import BagError

#: custom_data key: JSON of what reindex did (see the module docstring).
REPAIRED_KEY = 'repaired'
#: custom_data key: the scenario's planned duration in seconds of sim time.
PLANNED_DURATION_KEY = 'planned_duration_s'
#: how much earlier than planned a bag may end and still be complete: the last messages
#: are logged at the newest /clock the recorder had, which trails the plant's final tick
#: by the loop's own lag (a few periods at 100-1000 Hz), and a scenario's duration need
#: not be a whole number of periods. A cut bag loses at least a chunk (0.1 s of wall
#: time at the recorder's flush period) or the run's tail.
END_TOLERANCE_S = 0.1

_NS_PER_S = 1_000_000_000


def repaired_label(end_ns: int | None, bytes_dropped: int, dropped: str, at=None) -> str:
    """Return the ``repaired`` label reindex writes (JSON); ``at`` defaults to now (UTC)."""
    when = at or datetime.now(UTC)
    return json.dumps(
        {
            'at': when.isoformat(timespec='seconds').replace('+00:00', 'Z'),
            'last_complete_chunk_end_ns': end_ns,
            'bytes_dropped': int(bytes_dropped),
            'dropped': dropped,
        }
    )


def parse_repaired(where: str, value: Any) -> dict | None:
    """Parse the ``repaired`` label into a mapping (None: the bag was not repaired).

    Raises
    ------
    BagError
        Not JSON, or not the mapping reindex writes (naming ``where``).
    """
    if value is None:
        return None
    try:
        record = json.loads(value) if isinstance(value, str) else value
    except json.JSONDecodeError as exc:
        raise BagError(f'{where}: custom_data {REPAIRED_KEY} is not JSON ({exc.msg})') from None
    end = record.get('last_complete_chunk_end_ns') if isinstance(record, dict) else None
    dropped = record.get('bytes_dropped') if isinstance(record, dict) else None
    if (
        not isinstance(record, dict)
        or not isinstance(record.get('at'), str)
        or not (end is None or (isinstance(end, int) and not isinstance(end, bool)))
        or not (isinstance(dropped, int) and not isinstance(dropped, bool) and dropped >= 0)
    ):
        raise BagError(
            f'{where}: custom_data {REPAIRED_KEY} must be a JSON object with at, '
            f'last_complete_chunk_end_ns and bytes_dropped >= 0, got {value!r}'
        )
    return record


def parse_planned_duration(where: str, value: Any) -> float | None:
    """Parse the ``planned_duration_s`` label into seconds (None: the bag does not say).

    Raises
    ------
    BagError
        Not a finite number > 0 (naming ``where``).
    """
    if value is None:
        return None
    try:
        seconds = float(value)
    except (TypeError, ValueError):
        seconds = math.nan
    if not math.isfinite(seconds) or seconds <= 0:
        raise BagError(
            f'{where}: custom_data {PLANNED_DURATION_KEY} must be a number of seconds > 0, '
            f'got {value!r}'
        )
    return seconds


def repaired_warning(path, record: dict) -> str:
    """One line: the bag at ``path`` was repaired, when, and what was cut."""
    end = record.get('last_complete_chunk_end_ns')
    where = 'no complete chunk' if end is None else f'log time {end / _NS_PER_S:.3f} s'
    what = f': {record["dropped"]}' if record.get('dropped') else ''
    return (
        f'{path}: repaired by reindex at {record["at"]}: it holds '
        f'what was flushed, up to the last complete chunk ({where}); '
        f'{record["bytes_dropped"]} bytes after it were dropped{what}'
    )


def short_warning(path, planned_s: float, end_ns: int | None) -> str | None:
    """One line if the bag ends before its planned duration (None: it does not)."""
    end_s = 0.0 if end_ns is None else end_ns / _NS_PER_S
    if planned_s - end_s <= END_TOLERANCE_S:
        return None
    return (
        f'{path}: ends early: its messages end at {end_s:.3f} s of the planned '
        f'{planned_s:g} s ({planned_s - end_s:.3f} s missing; more than {END_TOLERANCE_S:g} s '
        'short: the run or its recording was cut)'
    )
