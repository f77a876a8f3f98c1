"""Bags written as the recorder would, without running the graph (for analysis and CLI tests)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

from aeropend_msgs_util import cdr
from aeropend_msgs_util.bag import BagWriter

NS = '/x'
JOINT_STATE = 'sensor_msgs/msg/JointState'


def rclpy_joint_state(sec, nanosec, **fields) -> bytes:
    """What a raw subscription delivers: rclpy's CDR, with its garbage padding."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    msg = JointState(
        name=list(fields.get('name', ())),
        position=list(fields.get('position', ())),
        velocity=list(fields.get('velocity', ())),
        effort=list(fields.get('effort', ())),
    )
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = fields.get('frame_id', '')
    return serialize_message(msg)


def step_bag(
    path: Path,
    *,
    n: int = 3001,
    torque: str | None = 'model',
    missing=(),
    empty_topics=(),
    lost: dict | None = None,
    encode=cdr.encode_joint_state,
    unfinished: bool = False,
    strays: dict | None = None,
    second_run: int = 0,
    labels: dict | None = None,
    chunk_size: int = 1024 * 1024,
) -> Path:
    """A first-order step (tau = 0.2 s) to 1 rad at t = 1 s, sampled at 1 kHz.

    Parameters
    ----------
    torque : {'model', 'zero', None}
        ``applied_torque``/``torque_command`` proportional to the error, all exactly 0,
        or no torque topics at all.
    missing : iterable of int
        Encoder samples (indexes) that are not in the bag.
    empty_topics : iterable of str
        Topics (relative to the namespace) added but never written.
    lost : dict, optional
        ``{relative topic: count}`` declared with ``set_lost``.
    encode : callable
        The JointState encoder (``cdr.encode_joint_state`` or :func:`rclpy_joint_state`).
    unfinished : bool
        Leave the bag as a writer killed after its last flush() leaves it (no summary).
    strays : dict, optional
        ``{k: value}``: an encoder sample of another writer (a stray ``ros2 topic pub``),
        stamped like sample ``k`` and written after it.
    second_run : int
        After the run, a second one of this many samples from t = 0 again (a restarted
        plant), its step twice as slow (tau = 0.4 s), logged at its sim time (so log
        times go back, as a sim-time recorder's do).
    labels : dict, optional
        More custom_data labels (e.g. ``planned_duration_s``).
    chunk_size : int
        The writer's chunk size (bytes): small ones, as the recorder's 0.1 s chunks.

    Returns
    -------
    Path
        ``path``.
    """
    missing = set(missing)
    live = path.with_name(path.name + '.live') if unfinished else path
    bag = BagWriter(
        live,
        custom_data={'scenario': 'synthetic', **(labels or {})},
        storage_filename=f'{path.name}_0.mcap',
        chunk_size=chunk_size,
    )
    topics = ['encoder', 'reference'] + (['torque_command', 'applied_torque'] if torque else [])
    for topic in topics + list(empty_topics):
        bag.add_topic(f'{NS}/{topic}', JOINT_STATE)
    strays = strays or {}
    for run, (samples, tau) in enumerate(((n, 0.2), (second_run, 0.4))):
        for k in range(samples):
            t = k * 1e-3
            stamp = divmod(k * 1_000_000, 1_000_000_000)
            r = 1.0 if t >= 1.0 else 0.0
            y = 0.0 if t < 1.0 else 1.0 - math.exp(-(t - 1.0) / tau)
            log = k * 1_000_000
            if k not in missing or run:
                bag.write(f'{NS}/encoder', encode(*stamp, name=['pivot'], position=[y]), log)
            if k in strays and not run:
                bag.write(
                    f'{NS}/encoder', encode(*stamp, name=['pivot'], position=[strays[k]]), log
                )
            bag.write(f'{NS}/reference', encode(*stamp, name=['pivot'], position=[r]), log)
            if torque:
                u = 0.0 if torque == 'zero' else 0.5 * (r - y)
                for topic in ('torque_command', 'applied_torque'):
                    bag.write(f'{NS}/{topic}', encode(*stamp, name=['pivot'], effort=[u]), log)
    for topic, count in (lost or {}).items():
        bag.set_lost(f'{NS}/{topic}', count)
    if unfinished:
        bag.flush()
        shutil.copytree(live, path)  # what is on disk now, before close() finishes it
    bag.close()
    return path
