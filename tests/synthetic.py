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
    torque_gap: tuple[int, int] | None = None,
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
    torque_gap : (int, int), optional
        Samples ``[first, last)`` with no torque (a controller and motor killed).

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
            if torque and not (torque_gap and torque_gap[0] <= k < torque_gap[1] and not run):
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


def restart_bag(path: Path, *, old_end_ms: int = 800, new_end_ms: int = 1000) -> Path:
    """A by-hand bag across a SIGKILLed plant restarted, in the shape a real one has.

    From the bags of ``benchmarks/restart_bags.py`` (the README's graph, realtime at
    1 kHz, the plant SIGKILLed and started again while the recorder records; e.g. one
    whose encoder holds t = 0.547..5.642 s, then 2.452..4.084 s), at 1 kHz, in ms:

    - the old plant's run, encoder, reference and torques on every tick, from 500 (the
      recorder matched it late) to ``old_end_ms``, logged at their sim time; then the
      old controller's and motor's answers to its last tick (stragglers), after it;
    - the new plant's timeline starts at 0 again, but its encoder and /clock reach the
      recorder only from 200 on (Fast DDS matched it late: the samples before are not in
      the bag); the reference and torques of the nodes that lived on, which matched the
      new plant sooner, come first, stamped 100-199, logged at the old run's last sim
      time (the recorder has no new /clock yet);
    - then the new run to ``new_end_ms``, with a step of the reference at 500 (tau 0.1 s).

    The stragglers carry a torque of 5 N m, beyond anything of the new run (whose own
    peak is 0.5 N m), so that one taken into the new timeline shows.
    """
    bag = BagWriter(path, custom_data={'scenario': 'synthetic'}, storage_filename='r_0.mcap')
    for topic in ('encoder', 'reference', 'torque_command', 'applied_torque'):
        bag.add_topic(f'{NS}/{topic}', JOINT_STATE)
    ms = 1_000_000

    def joint(topic, k, log, **field):
        stamp = divmod(k * ms, 1_000_000_000)
        bag.write(f'{NS}/{topic}', cdr.encode_joint_state(*stamp, name=['pivot'], **field), log)

    def tick(k, log, y, r, u):
        joint('encoder', k, log, position=[y])
        joint('reference', k, log, position=[r])
        joint('torque_command', k, log, effort=[u])
        joint('applied_torque', k, log, effort=[u])

    for k in range(500, old_end_ms + 1):
        tick(k, k * ms, 0.25, 0.0, 0.01)
    for topic in ('torque_command', 'applied_torque'):  # answers to the old last tick
        joint(topic, old_end_ms, old_end_ms * ms, effort=[5.0])
    for k in range(100, 200):  # the new timeline, before the new plant reached the recorder
        joint('reference', k, old_end_ms * ms, position=[0.0])
        joint('torque_command', k, old_end_ms * ms, effort=[0.0])
    for k in range(200, new_end_ms + 1):
        r = 1.0 if k >= 500 else 0.0
        y = 0.0 if k < 500 else 1.0 - math.exp(-(k - 500) / 100)
        tick(k, k * ms, y, r, 0.5 * (r - y))
    bag.close()
    return path
