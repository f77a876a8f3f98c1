"""Time series, metrics and figures from any bag the project recorded (ROS-free).

Series are read from header stamps (sim time), not from log times: a lockstep run's
samples then line up exactly, whatever the recorder's receive times were.

The bag's JointState, Int32 and String topics are decoded a whole topic at a time by
:mod:`aeropend_msgs_util.cdr` (numpy, straight from the CDR bytes); any other type, or
CDR that is not little-endian, goes through mcap_ros2's generic decoder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aeropend_control import metrics as m
from aeropend_msgs_util import cdr
from aeropend_msgs_util.bag import BagError, BagReader, TopicPayloads

#: topic short name -> (field, how many values per sample)
SERIES = {
    'encoder': ('position', 1),
    'reference': ('position', 1),
    'torque_command': ('effort', 1),
    'applied_torque': ('effort', 1),
    'motor_voltages': ('effort', 2),
    'switching_index': ('data', 0),  # std_msgs/Int32: no header, timed by log time
    'active_controller': ('data', 0),  # std_msgs/String, latched, on each change
}

Bag = str | Path | BagReader


@dataclass
class Series:
    """One topic's samples: times and values, of equal length."""

    t: np.ndarray  # seconds (header stamps)
    v: np.ndarray  # (n,) or (n, k)


def open_bag(bag: Bag) -> BagReader:
    """``bag`` itself if it is an open BagReader, else a BagReader of that path."""
    return bag if isinstance(bag, BagReader) else BagReader(bag)


def load_series(bag: Bag, namespace: str | None = None) -> dict[str, Series]:
    """Read every known topic of a bag as stamped arrays.

    The keys are the topics' names relative to the graph's namespace (that of the encoder
    topic, unless ``namespace`` is given).

    Parameters
    ----------
    bag : path or BagReader
        The bag (folder or .mcap file), or a reader already open on it.
    namespace : str, optional
        The graph's namespace, e.g. ``'/breganon_pi_step'``.

    Returns
    -------
    SeriesSet
        A dict of str to Series: JointState topics timed by their header stamps, with
        the first value (two for ``motor_voltages``) of their field; messages with fewer
        values are left out. ``switching_index`` and ``active_controller`` are timed by
        log time. Each series is sorted by time (stable). Samples a run's numbers cannot
        be made of are left out too, each kind said in a line of its ``left_out``: values
        not finite, encoder samples out of line, and every timeline but the last
        (:func:`_what_to_analyse`).

    Raises
    ------
    BagError
        When the namespace is not given and the bag has no encoder topic or several, or
        a message cannot be decoded as a series of its field.
    """
    reader = open_bag(bag)
    topics = reader.topics()
    if namespace is None:
        encoders = [t for t in topics if t.rsplit('/', 1)[-1] == 'encoder']
        if len(encoders) != 1:
            raise BagError(
                f'{reader.path}: expected one encoder topic, found {encoders}; '
                f'topics are {sorted(topics)}'
            )
        namespace = encoders[0].rsplit('/', 1)[0]
    ns = namespace.rstrip('/')
    by_short = {}
    for topic in topics:
        if topic.rsplit('/', 1)[-1] in SERIES:
            # keys are relative to the graph's namespace: 'encoder', 'hinf/torque_command'
            by_short[topic[len(ns) + 1 :] if topic.startswith(ns + '/') else topic.lstrip('/')] = (
                topic
            )
    payloads = reader.payloads(list(by_short.values()))
    raw = {}
    for short, topic in by_short.items():
        field, width = SERIES[short.rsplit('/', 1)[-1]]
        try:
            got = _fast_series(payloads[topic], field, width)
        except cdr.CdrError:
            got = None  # e.g. big-endian CDR from another middleware
        if got is None:
            got = _generic_series(reader, topic, payloads[topic], field, width)
        raw[short] = got
    out = SeriesSet()
    for short, (t, v, _position, _ns) in _what_to_analyse(raw, out).items():
        order = np.argsort(t, kind='stable')
        out[short] = Series(t[order], v[order])
    return out


class SeriesSet(dict):
    """The result of :func:`load_series`: a dict of topic name to :class:`Series`.

    ``left_out`` holds one line for each kind of sample it left out (not finite, out of
    line, another timeline); ``timelines`` how many timelines the encoder's stamps hold
    (1: one run; more: a plant restarted, a replay looped, and only the last is kept),
    and ``timeline_spans`` one line for each of them, in the bag's order.
    """

    def __init__(self) -> None:
        super().__init__()
        self.left_out: list[str] = []
        self.timelines = 1
        self.timeline_spans: list[str] = []


def _fast_series(p: TopicPayloads, field: str, width: int):
    """Return (t, v, position, stamp_ns) of a topic the cdr module decodes, else None."""
    if width == 0:
        if p.type_name == cdr.INT32:
            return (
                p.log_time_ns * 1e-9,
                cdr.int32_column(p.data).astype(float),
                p.position,
                p.log_time_ns,
            )
        if p.type_name == cdr.STRING:
            return (
                p.log_time_ns * 1e-9,
                np.array(cdr.string_column(p.data), dtype=object),
                p.position,
                p.log_time_ns,
            )
        return None
    if p.type_name != cdr.JOINT_STATE:
        return None
    column = cdr.joint_state_column(p.data, field, width)
    keep = column.complete
    # the same float operations as stamp.sec + stamp.nanosec * 1e-9 per message
    t = column.sec[keep] + column.nanosec[keep] * 1e-9
    v = column.values[keep]
    ns = column.sec[keep].astype(np.int64) * 1_000_000_000 + column.nanosec[keep]
    return t, (v[:, 0] if width == 1 else v), p.position[keep], ns


def _generic_series(reader: BagReader, topic: str, p: TopicPayloads, field: str, width: int):
    """Return (t, v, position, stamp_ns) of a topic, decoded message by message.

    mcap_ros2's decoder reads any ROS 2 type.
    """
    decode = reader.decoder_for(topic)
    t, v, position, ns = [], [], [], []
    # (one entry per message in each: BagReader.payloads appends the three together)
    for log_ns, data, where in zip(
        p.log_time_ns.tolist(), p.data, p.position.tolist(), strict=True
    ):
        try:
            msg = decode(data)
            if width == 0:
                t.append(log_ns * 1e-9)
                v.append(getattr(msg, field))
                position.append(where)
                ns.append(log_ns)
                continue
            values = list(getattr(msg, field))
            stamp = msg.header.stamp
        except AttributeError as exc:
            raise BagError(
                f'{reader.path}: topic {topic} ({p.type_name}) cannot be read '
                f'as a series of {field}: {exc}'
            ) from None
        except Exception as exc:
            raise BagError(
                f'{reader.path}: cannot decode a message on {topic} at '
                f'{log_ns} ns: {type(exc).__name__}: {exc}'
            ) from None
        if len(values) < width:
            continue
        t.append(stamp.sec + stamp.nanosec * 1e-9)
        v.append(values[:width] if width > 1 else values[0])
        position.append(where)
        ns.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
    v_arr = np.asarray(v, dtype=object if v and isinstance(v[0], str) else float)
    if width > 1:
        v_arr = v_arr.reshape(-1, width)
    return (
        np.asarray(t, dtype=float),
        v_arr,
        np.asarray(position, dtype=np.int64),
        np.asarray(ns, dtype=np.int64),
    )


def _what_to_analyse(raw: dict, found: SeriesSet) -> dict:
    """Keep the samples a bag's numbers can be made of; say each kind of the others.

    A line goes into ``found.left_out`` for each kind left out (nothing is dropped
    unsaid), and ``found.timelines`` counts the encoder's timelines:

    - values that are not finite (a stray ``ros2 topic pub`` of a NaN: the recorder records
      every writer), on any topic;
    - encoder samples out of line, or of a stamp already seen, judged in the order they
      reached the recorder by the stamp policy the nodes follow (``streams.StampTimeline``:
      a jump is a new timeline only if the samples after it continue it);
    - every timeline but the last, when the stamps went back (a plant restarted, a replay
      looped): its encoder samples, and on the other topics what came before the last
      timeline's, is stamped outside its span, or came before its first encoder sample
      stamped after it (the old nodes' answers to the old plant's last ticks, recorded
      after them: a real restart's shape, ``tests/synthetic.restart_bag``), so each run
      is on its own, never overlaid.
    """
    left_out = found.left_out
    out = {}
    for short, (t, v, position, ns) in raw.items():
        if v.dtype != object and len(v):
            bad = ~(np.isfinite(v) if v.ndim == 1 else np.all(np.isfinite(v), axis=1))
            if bad.any():
                kinds = sorted({str(x) for x in np.asarray(v[bad]).ravel() if not np.isfinite(x)})
                left_out.append(
                    f'{short}: {int(bad.sum())} sample(s) not finite '
                    f'({", ".join(kinds)}) left out, the first stamped t = '
                    f'{t[bad][0]:.6g} s'
                )
                t, v, position, ns = t[~bad], v[~bad], position[~bad], ns[~bad]
        out[short] = (t, v, position, ns)
    if 'encoder' not in out or len(out['encoder'][0]) < 2:
        return out
    t, v, position, ns = out['encoder']
    timeline = _timelines(ns, position)
    if timeline is None:  # one timeline, every sample in line: the common case
        return out
    keep = timeline == timeline.max()
    stray = int(np.sum(timeline == -1))
    if stray:
        left_out.append(
            f'encoder: {stray} sample(s) out of line with the stream, or of a '
            f"stamp already seen, left out (another writer's: the recorder "
            f'records every writer)'
        )
    earlier = sorted(set(timeline[(timeline >= 0) & ~keep].tolist()))
    if not earlier:
        out['encoder'] = (t[keep], v[keep], position[keep], ns[keep])
        return out
    found.timelines = len(earlier) + 1
    spans = [
        f't = {t[timeline == k].min():.6g}..{t[timeline == k].max():.6g} s '
        f'({int(np.sum(timeline == k))} encoder samples)'
        for k in earlier
    ]
    lo, hi = t[keep].min(), t[keep].max()
    found.timeline_spans = [f'{i + 1}: {span}' for i, span in enumerate(spans)] + [
        f'{len(spans) + 1}: t = {lo:.6g}..{hi:.6g} s ({int(keep.sum())} encoder samples)'
    ]
    left_out.append(
        f'the bag holds {len(earlier) + 1} timelines (the stamps went back: a '
        f'plant restarted, a replay looped): analysed the last, t = {lo:.6g}..'
        f'{hi:.6g} s ({int(keep.sum())} encoder samples); left out ' + ', '.join(spans)
    )
    start = int(position[(timeline >= 0) & ~keep].max()) + 1  # after the earlier ones
    first = int(position[keep].min())  # the last timeline's first encoder sample
    margin = 20 * float(np.median(np.diff(np.sort(t[keep])))) if keep.sum() > 1 else 0.0
    for short, (ts, vs, ps, nss) in out.items():
        if short == 'encoder':
            out[short] = (t[keep], v[keep], position[keep], ns[keep])
            continue
        mine = ps >= start
        if SERIES[short.rsplit('/', 1)[-1]][1] == 0:
            before = np.flatnonzero(~mine)  # a latched state carries over
            if len(before):
                mine[before[np.argmax(ps[before])]] = True
        else:
            mine &= (ts >= lo - margin) & (ts <= hi + margin)
            # recorded before the last timeline's first encoder sample, stamped after it:
            # the old controller's and motor's answers to the old plant's last ticks
            mine &= ~((ps < first) & (ts > lo + margin))
        out[short] = (ts[mine], vs[mine], ps[mine], nss[mine])
    return out


def _timelines(ns: np.ndarray, position: np.ndarray) -> np.ndarray | None:
    """Return each encoder sample's timeline (0, 1, ...; -1: left out), or None.

    The stamps are judged in the order the recorder got them; None when every step is
    simply in line (no need to).
    """
    order = np.argsort(position, kind='stable')
    stamps = ns[order]
    steps = np.diff(stamps)
    if np.all(steps > 0) and steps.max() <= max(10_000_000, 20 * int(steps.min())):
        return None
    from aeropend_msgs_util.streams import DUPLICATE, GAP, HELD, NEW_TIMELINE, StampTimeline

    policy = StampTimeline()
    timeline = np.full(len(stamps), -1)
    current = 0
    for i, stamp in enumerate(stamps.tolist()):
        admission = policy.admit(stamp, i)
        if admission.verdict in (DUPLICATE, HELD):
            continue
        if admission.verdict == NEW_TIMELINE:
            current += 1
        for _, j in (
            admission.released if admission.verdict in (GAP, NEW_TIMELINE) else [(stamp, i)]
        ):
            timeline[j] = current
    out = np.empty_like(timeline)
    out[order] = timeline
    return out


def on_encoder_grid(series: dict[str, Series], name: str) -> np.ndarray | None:
    """Return a topic's values at the encoder stamps (zero-order hold); None if absent."""
    if name not in series or len(series[name].t) == 0:
        return None
    s, t = series[name], series['encoder'].t
    idx = np.searchsorted(s.t, t, side='right') - 1
    idx = np.clip(idx, 0, len(s.t) - 1)
    return s.v[idx]


def bag_metrics(bag: Bag, spec: dict | None = None) -> dict:
    """Measure a recorded run: its step, profile or swap metrics and its warnings.

    Step metrics (kind 'step'), per-step metrics of a profile (kind 'profile') or the
    bumps of controller switches (kind 'swap'), plus what makes the run suspect; of a
    re-evaluation's bag (``open_loop: true``), its commands compared with the run's
    (kind 'open_loop': ``reevaluate.open_loop_comparison``).

    With no spec, a single change of the reference is read as a step, several as a profile.

    Parameters
    ----------
    bag : path or BagReader
        The bag, or a reader open on it.
    spec : dict, optional
        A scenario's ``metrics``: ``kind``, ``t_step``, ``band`` (default 0.02),
        ``switch_times``.

    Returns
    -------
    dict
        The metrics (JSON-ready); ``'warnings'`` lists, one line each, whatever means the
        run is not what its numbers look like (see :func:`bag_warnings`).

    Raises
    ------
    BagError
        When the bag has no encoder samples or no reference, or a step spec meets a
        reference that never changes.
    """
    reader = open_bag(bag)
    bag_path = reader.path
    if reader.custom_data().get('open_loop') == 'true':
        # a re-evaluation: commands the plant never felt, compared with the run's
        from .reevaluate import open_loop_comparison

        result = open_loop_comparison(bag_path)
        if reader.warning:
            result['warnings'].insert(0, reader.warning)
        return _jsonable(result)
    series = load_series(reader)
    warnings = bag_warnings(reader, series)
    if len(series['encoder'].t) == 0:
        raise BagError(f'{bag_path}: the encoder topic has no messages: nothing to measure')
    t, y = series['encoder'].t, series['encoder'].v
    r = on_encoder_grid(series, 'reference')
    if r is None:
        raise BagError(f'{bag_path}: no reference topic: metrics need one')
    u = on_encoder_grid(series, 'applied_torque')
    volts = on_encoder_grid(series, 'motor_voltages')
    spec = dict(spec or {})
    changes = np.flatnonzero(np.diff(r) != 0.0) + 1
    kind = spec.get('kind')
    if kind is None:
        ac = series.get('active_controller')
        kind = (
            'swap'
            if ac is not None and len(ac.t) > 1
            else 'step'
            if len(changes) == 1
            else 'profile'
        )
    band = spec.get('band', 0.02)
    counts = {k: int(len(v.t)) for k, v in series.items()}
    result = {
        'kind': kind,
        'samples': counts,
        't_end': float(t[-1]),
        'final_error': float(r[-1] - y[-1]),
    }
    mismatch = reader.custom_data().get('mismatch')
    if mismatch:
        result['mismatch'] = mismatch  # what the plant had that the controllers did not
    if u is not None:
        result['peak_torque'] = float(np.max(np.abs(u)))
    if volts is not None:
        result['peak_volts'] = [float(x) for x in np.max(volts, axis=0)]
    if kind == 'swap':
        times = spec.get('switch_times')
        if times is None:
            times = switch_stamps(series)
        result['switches'] = [swap_metrics(t, y, r, u, float(ts)) for ts in times]
        peak = result.get('peak_torque')
        for sw in result['switches']:
            sw['jump_percent_of_peak'] = 100.0 * abs(sw['torque_jump']) / peak if peak else None
        warnings += swap_warnings(series, result['switches'])
    elif kind == 'step':
        if len(changes) == 0:
            raise BagError(f'{bag_path}: the reference never changes: no step to measure')
        t_step = float(spec.get('t_step', t[changes[0]]))
        result['step'] = m.step_metrics(
            t, y, float(r[-1]), t_step=t_step, band=band, u=u, volts=volts
        )
    else:
        result['steps'] = m.profile_metrics(t, y, r, band=band, u=u, volts=volts)
        first = changes[0] if len(changes) else len(t)
        if first > 1 and r[0] != y[0]:
            # The run starts away from its first reference (e.g. the switched controller
            # from theta(0) = 0): that initial transient is a step too.
            result['initial_step'] = m.step_metrics(
                t[:first], y[:first], float(r[0]), t_step=float(t[0]), band=band
            )
    if 'switching_index' in series:
        result['switching'] = switching_summary(series['switching_index'])
    result['warnings'] = warnings
    return _jsonable(result)


#: end error: the largest |r - θ| over this last stretch of a run [s] (one figure for a rod
#: at rest, drifting or hunting alike; the comparison table's "error at the end")
END_WINDOW_S = 1.0
#: a torque the motors did not deliver: |applied - commanded| above this [N m]
UNDELIVERED_TOLERANCE = 1e-3


def comparison_row(bag: Bag, spec: dict | None = None) -> dict:
    """Measure one row of the README's controller comparison, from a bag.

    ``peak`` [rad] and ``overshoot_percent`` of the step (worst over the steps of a
    profile), ``settling_s`` (2 %, after the step; the worst step's; None if one never
    settles), ``end_error`` (max |r - θ| over the last ``END_WINDOW_S``), ``peak_torque``
    [N m], ``peak_volts`` (the larger motor's), and ``undelivered_s``: how long the motors
    gave the rod something else than the command (saturation, a dead band), by more than
    ``UNDELIVERED_TOLERANCE``.
    """
    spec = dict(spec or {})
    series = load_series(bag)
    t, y = series['encoder'].t, series['encoder'].v
    r = on_encoder_grid(series, 'reference')
    u = on_encoder_grid(series, 'applied_torque')
    cmd = on_encoder_grid(series, 'torque_command')
    volts = on_encoder_grid(series, 'motor_voltages')
    band = spec.get('band', 0.02)
    if spec.get('kind') == 'step':
        steps = [m.step_metrics(t, y, float(r[-1]), t_step=float(spec['t_step']), band=band)]
    else:
        steps = m.profile_metrics(t, y, r, band=band)
    settle = [s['settling_time'] for s in steps]
    dt = float(np.median(np.diff(t)))
    end = t >= t[-1] - END_WINDOW_S
    return _jsonable(
        {
            'peak': max(s['peak'] for s in steps),
            'overshoot_percent': max(s['overshoot_percent'] for s in steps),
            'settling_s': None if any(x is None for x in settle) else max(settle),
            'end_error': float(np.max(np.abs(r[end] - y[end]))),
            'peak_torque': float(np.max(np.abs(u))) if u is not None else None,
            'peak_volts': float(np.max(volts)) if volts is not None else None,
            'undelivered_s': (
                float(np.sum(np.abs(cmd - u) > UNDELIVERED_TOLERANCE)) * dt
                if u is not None and cmd is not None
                else None
            ),
        }
    )


def bag_warnings(reader: BagReader, series: dict[str, Series]) -> list[str]:
    """List, one line each, what makes a run not what its metrics look like.

    - the bag is unfinished (its recorder was killed; :attr:`BagReader.warning`);
    - a recorded topic holds no messages;
    - the loop never moved: no ``torque_command``/``applied_torque`` topic, or every
      applied torque (the command without an applied topic) exactly 0 while the
      reference changes (an unpowered rod "tracks" a step with 0 % overshoot);
    - encoder samples are missing: spacings of the stamps longer than 1.5 median
      periods (how many samples, the largest gap);
    - the recorder declared lost messages (``messages_lost`` in metadata.yaml);
    - what :func:`load_series` left out (``series.left_out``);
    - the commands or applied torques stopped for over ``COMMAND_GAP_S`` while the
      encoder went on (a controller or motor killed and restarted: the plant's timeline
      goes on, so nothing else in the bag tells).
    """
    warnings = []
    if reader.warning:
        warnings.append(reader.warning)
    warnings += getattr(series, 'left_out', [])
    for topic, count in reader.message_counts().items():
        if count == 0:
            warnings.append(f'{topic}: no messages (the topic was recorded but is empty)')
    torque_name = next(
        (k for k in ('applied_torque', 'torque_command') if k in series and len(series[k].t)), None
    )
    reference = series.get('reference')
    moves = reference is not None and bool(np.any(np.diff(reference.v) != 0))
    if torque_name is None:
        warnings.append(
            'no torque_command or applied_torque messages: the loop never '
            'drove the rod (these metrics are of an unpowered run)'
        )
    elif moves and not np.any(series[torque_name].v != 0):
        warnings.append(
            f'{torque_name}: all {len(series[torque_name].t)} torques are '
            'exactly 0 while the reference changes: the loop never moved'
        )
    gaps = m.sample_gaps(series['encoder'].t) if 'encoder' in series else None
    if gaps is not None and gaps.missing:
        warnings.append(
            f'encoder: {gaps.missing} samples missing in {gaps.gaps} gaps (spacings over '
            f'{m.GAP_FACTOR:g} x the median period of {gaps.period * 1e3:.4g} ms); largest '
            f'gap {gaps.largest * 1e3:.4g} ms, ending at t = {gaps.largest_at:.4f} s'
        )
    for name, who in (('torque_command', 'controller'), ('applied_torque', 'motor')):
        line = _command_gaps(series, name, who)
        if line:
            warnings.append(line)
    lost = {t: n for t, n in reader.lost_counts().items() if n}
    if lost:
        warnings.append(
            f'the recorder lost {sum(lost.values())} messages: '
            + ', '.join(f'{t} {n}' for t, n in lost.items())
        )
    return warnings


#: A command topic silent this long [s] while the encoder goes on is a node that stopped:
#: ten times the motor's 50 ms watchdog (the motors were off), and less than a killed
#: node takes to come back by hand (1.4 s for a motor, 2.5 s for hinf, on two cores);
#: a loaded machine's stalls stay under it (the by-hand graph's ``MAX_STALL_MS``).
COMMAND_GAP_S = 0.5


def _command_gaps(series: dict[str, Series], name: str, who: str) -> str | None:
    """One line for the gaps over ``COMMAND_GAP_S`` in topic ``name`` (None: none).

    Within the encoder's span (a node that starts late, or stops before the end, is
    how a by-hand run starts and ends).
    """
    if name not in series or 'encoder' not in series or len(series[name].t) < 2:
        return None
    t, enc = series[name].t, series['encoder'].t
    steps = np.diff(t)
    gaps = [
        g
        for g in np.flatnonzero(steps > COMMAND_GAP_S)
        if np.searchsorted(enc, t[g + 1]) - np.searchsorted(enc, t[g], side='right') > 0
    ]
    if not gaps:
        return None
    longest = gaps[np.argmax(steps[gaps])]
    return (
        f'{name}: {len(gaps)} gap(s) over {COMMAND_GAP_S:g} s while the encoder went on, '
        f'the longest {steps[longest]:.3f} s after t = {t[longest]:.4f} s (the {who} '
        f'stopped or was restarted: these metrics include its absence)'
    )


def switch_stamps(series: dict[str, Series]) -> list[float]:
    """Return the stamps of the samples where the forwarded command changes hands.

    They are read from the bag itself: the selector forwards a controller's float
    exactly, so the driver of each sample is the controller whose own command equals it
    (exact, unlike log times).
    """
    forwarded = series.get('torque_command')
    own = {
        k.split('/')[0]: dict(zip(v.t, v.v, strict=True))
        for k, v in series.items()
        if k.endswith('/torque_command')
    }
    if forwarded is None or len(own) < 2:
        return []
    stamps, driver = [], None
    for t, v in zip(forwarded.t, forwarded.v, strict=True):
        who = [c for c, values in own.items() if values.get(t) == v]
        if len(who) == 1 and who[0] != driver:
            if driver is not None:
                stamps.append(float(t))
            driver = who[0]
    return stamps


def swap_metrics(t, y, r, u, t_switch: float, window: float = 2.0) -> dict:
    """Measure the bump of a controller switch at ``t_switch``.

    The bump is the applied torque at the first sample of the new controller minus the
    one before, and the tracking error it causes over the next ``window`` seconds
    against the error just before.

    Raises
    ------
    BagError
        When there is no applied torque around the switch.
    """
    k = int(np.searchsorted(t, t_switch - 1e-9))
    if u is None or not 0 < k < len(t):
        raise BagError(f'no applied torque around the switch at t = {t_switch:g} s')
    after = (t >= t[k]) & (t < t[k] + window)
    err = np.abs(r - y)
    return {
        't': float(t[k]),
        'torque_before': float(u[k - 1]),
        'torque_after': float(u[k]),
        'torque_jump': float(u[k] - u[k - 1]),
        'error_before': float(err[k - 1]),
        'max_error_after': float(err[after].max()),
    }


#: a switch's torque jump measures bumpless transfer only if the loop was settled before
#: it: |r - θ| at most this [rad] over SETTLED_WINDOW_S before the switch (3°, the by-hand
#: tests' band: a rod held up is within a few mrad, one falling or swinging is not)
SETTLED_BAND = 0.05
SETTLED_WINDOW_S = 0.5
#: and only if the new controller's commands drove the motors after it: forwarded
#: commands for at least this share of the encoder samples in the second after it
FORWARDED_SHARE = 0.5


def swap_warnings(series: dict[str, Series], switches: list[dict]) -> list[str]:
    """List, one line each, the switches whose jump says nothing of bumpless transfer.

    Such a switch came when the loop was not settled before it (the rod not up; why:
    docs/notes/bagtools.md), or the new controller's commands did not drive the motors
    after it (the selector refused them: the motors were off). Each switch also gets
    ``settled_before`` (bool) and ``forwarded_after`` (share of encoder samples).
    """
    enc = series['encoder']
    r = on_encoder_grid(series, 'reference')
    cmd = series.get('torque_command')
    out = []
    for sw in switches:
        ts = sw['t']
        before = (enc.t >= ts - SETTLED_WINDOW_S) & (enc.t < ts)
        worst = float(np.max(np.abs(r[before] - enc.v[before]))) if before.any() else math.inf
        sw['settled_before'] = worst <= SETTLED_BAND
        if not sw['settled_before']:
            out.append(
                f'switch at t = {ts:g} s: the loop was not settled before it (|r - θ| '
                f'up to {worst:.3g} rad in the {SETTLED_WINDOW_S:g} s before, over '
                f'{SETTLED_BAND:g}): its torque jump of {sw["torque_jump"]:.3g} N m '
                f'says nothing of bumpless transfer'
            )
        after = (enc.t >= ts) & (enc.t < ts + 1.0)
        n = int(after.sum())
        # (the same stamps make the same floats: both are sec + nanosec * 1e-9)
        got = int(np.isin(enc.t[after], cmd.t).sum()) if cmd is not None else 0
        sw['forwarded_after'] = got / n if n else None
        if n and got / n < FORWARDED_SHARE:
            out.append(
                f'switch at t = {ts:g} s: only {got} of the {n} encoder samples in '
                f'the second after it got a forwarded torque_command (the motors '
                f'were off): its torque jump says nothing of bumpless transfer'
            )
    return out


def switching_summary(s: Series) -> dict:
    """Return the fraction of samples on each gain index, and switches per second."""
    sigma = s.v.astype(int)
    values, counts = np.unique(sigma, return_counts=True)
    span = float(s.t[-1] - s.t[0]) if len(s.t) > 1 else 0.0
    switches = int(np.count_nonzero(np.diff(sigma)))
    return {
        'fractions': {
            str(int(v)): float(c) / len(sigma) for v, c in zip(values, counts, strict=True)
        },
        'switches': switches,
        'switches_per_s': switches / span if span else None,
    }


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def plot_bag(bag: Bag, png: str | Path, title: str = '', warn=None) -> Path:
    """Draw angle with reference, error, torque, voltages: Breganon 2021 Fig. 9's panels.

    The folder of ``png`` is created first, so a place that cannot hold it fails (as an
    OSError naming it) before the bag is read. What :func:`load_series` left out (another
    timeline, samples not finite) is not drawn: ``warn(line)`` is called for each, and
    the figure's title says so.

    Returns
    -------
    Path
        The file written: ``.png`` is added to a name without a suffix.

    Raises
    ------
    ValueError
        When ``png`` is a folder without a suffix (one that exists, or a name ending in
        ``/``), naming the file to give instead.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    folder = str(png).endswith('/') or Path(png).is_dir()
    png = Path(png)
    if folder and not png.suffix:
        raise ValueError(f'{png}: is a folder: give the figure file, e.g. {png / "figure.png"}')
    if not png.suffix:  # matplotlib would add it: return the file that is really written
        png = png.with_name(png.name + '.png')
    png.parent.mkdir(parents=True, exist_ok=True)
    series = load_series(bag)
    for line in series.left_out:
        if warn is not None:
            warn(line)
    if series.left_out:
        title = (title + '\n' if title else '') + (
            'the last of several timelines only'
            if any('timelines' in x for x in series.left_out)
            else 'samples left out: see the warnings'
        )
    t, y = series['encoder'].t, series['encoder'].v
    r = on_encoder_grid(series, 'reference')
    extra = [k for k in ('motor_voltages', 'switching_index') if k in series]
    panels = 3 + len(extra)
    # constrained layout: tight_layout left the torque label outside the figure once
    # negative torques widened that panel's tick labels (issue 24)
    fig, ax = plt.subplots(panels, 1, figsize=(8, 2.2 * panels), sharex=True, layout='constrained')
    ax[0].plot(t, y, label='θ (encoder)')
    if r is not None:
        ax[0].plot(t, r, '--', label='reference')
        ax[1].plot(t, r - y)
    ax[0].set_ylabel('angle [rad]')
    ax[0].legend(loc='lower right')
    ax[1].set_ylabel('error [rad]')
    for name, style in (('torque_command', '-'), ('applied_torque', '--')):
        if name in series:
            ax[2].plot(series[name].t, series[name].v, style, label=name.replace('_', ' '))
    ax[2].set_ylabel('torque [N·m]')
    if ax[2].lines:
        ax[2].legend(loc='upper right')
    else:  # e.g. a bag of only encoder and reference
        ax[2].text(
            0.5,
            0.5,
            'no torque topic in this bag',
            ha='center',
            va='center',
            transform=ax[2].transAxes,
        )
    for a, name in zip(ax[3:], extra, strict=True):  # (3 + len(extra) panels)
        v = series[name]
        if name == 'motor_voltages':
            a.plot(v.t, v.v[:, 0], label='left motor')
            a.plot(v.t, v.v[:, 1], label='right motor')
            a.set_ylabel('voltage [V]')
            a.legend(loc='upper right')
        else:
            a.step(v.t, v.v, where='post', lw=0.6)
            a.set_ylabel('σ (gain index)')
    ax[-1].set_xlabel('time [s]')
    for a in ax:
        a.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.align_ylabels(ax)
    try:
        fig.savefig(png, dpi=110)
    finally:
        plt.close(fig)
    return png
