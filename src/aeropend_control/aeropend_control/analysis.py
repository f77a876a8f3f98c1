"""Time series, metrics and figures from any bag the project recorded (ROS-free).

Series are read from header stamps (sim time), not from log times: a lockstep run's
samples then line up exactly, whatever the recorder's receive times were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aeropend_msgs_util.bag import BagError, BagReader

from . import metrics as m

#: topic short name -> (field, how many values per sample)
SERIES = {
    'encoder': ('position', 1),
    'reference': ('position', 1),
    'torque_command': ('effort', 1),
    'applied_torque': ('effort', 1),
    'motor_voltages': ('effort', 2),
    'switching_index': ('data', 0),   # std_msgs/Int32: no header, timed by log time
    'active_controller': ('data', 0),  # std_msgs/String, latched, on each change
}


@dataclass
class Series:
    t: np.ndarray   # seconds (header stamps)
    v: np.ndarray   # (n,) or (n, k)


def load_series(bag_path: str | Path, namespace: str | None = None) -> dict[str, Series]:
    """Every known topic of a bag as stamped arrays, keyed by the topic's name relative to
    the graph's namespace (that of the encoder topic, unless ``namespace`` is given)."""
    with BagReader(bag_path) as reader:
        if namespace is None:
            encoders = [t for t in reader.topics() if t.rsplit('/', 1)[-1] == 'encoder']
            if len(encoders) != 1:
                raise BagError(f'{bag_path}: expected one encoder topic, found {encoders}; '
                               f'topics are {sorted(reader.topics())}')
            namespace = encoders[0].rsplit('/', 1)[0]
        ns = namespace.rstrip('/')
        by_short = {}
        for topic in reader.topics():
            if topic.rsplit('/', 1)[-1] in SERIES:
                # keys are relative to the graph's namespace: 'encoder', 'hinf/torque_command'
                by_short[topic[len(ns) + 1:] if topic.startswith(ns + '/')
                         else topic.lstrip('/')] = topic
        raw: dict[str, tuple[list, list]] = {s: ([], []) for s in by_short}
        short_of = {v: k for k, v in by_short.items()}
        for topic, log_ns, msg in reader.decoded(list(by_short.values())):
            short = short_of[topic]
            fld, width = SERIES[short.rsplit('/', 1)[-1]]
            if width == 0:
                raw[short][0].append(log_ns * 1e-9)
                raw[short][1].append(getattr(msg, fld))
                continue
            values = list(getattr(msg, fld))
            if len(values) < width:
                continue
            stamp = msg.header.stamp
            raw[short][0].append(stamp.sec + stamp.nanosec * 1e-9)
            raw[short][1].append(values[:width] if width > 1 else values[0])
    out = {}
    for short, (t, v) in raw.items():
        t_arr = np.asarray(t, dtype=float)
        v_arr = np.asarray(v, dtype=object if v and isinstance(v[0], str) else float)
        order = np.argsort(t_arr, kind='stable')
        out[short] = Series(t_arr[order], v_arr[order])
    return out


def on_encoder_grid(series: dict[str, Series], name: str) -> np.ndarray | None:
    """A topic's values at the encoder stamps (zero-order hold); None if absent."""
    if name not in series or len(series[name].t) == 0:
        return None
    s, t = series[name], series['encoder'].t
    idx = np.searchsorted(s.t, t, side='right') - 1
    idx = np.clip(idx, 0, len(s.t) - 1)
    return s.v[idx]


def bag_metrics(bag_path: str | Path, spec: dict | None = None) -> dict:
    """Step metrics (kind 'step') or per-step metrics of a profile (kind 'profile').

    With no spec, a single change of the reference is read as a step, several as a profile.
    """
    series = load_series(bag_path)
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
        kind = ('swap' if ac is not None and len(ac.t) > 1
                else 'step' if len(changes) == 1 else 'profile')
    band = spec.get('band', 0.02)
    counts = {k: int(len(v.t)) for k, v in series.items()}
    result = {'kind': kind, 'samples': counts, 't_end': float(t[-1]),
              'final_error': float(r[-1] - y[-1])}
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
            sw['jump_percent_of_peak'] = (100.0 * abs(sw['torque_jump']) / peak
                                          if peak else None)
    elif kind == 'step':
        if len(changes) == 0:
            raise BagError(f'{bag_path}: the reference never changes: no step to measure')
        t_step = float(spec.get('t_step', t[changes[0]]))
        result['step'] = m.step_metrics(t, y, float(r[-1]), t_step=t_step, band=band,
                                        u=u, volts=volts)
    else:
        result['steps'] = m.profile_metrics(t, y, r, band=band, u=u, volts=volts)
        first = changes[0] if len(changes) else len(t)
        if first > 1 and r[0] != y[0]:
            # The run starts away from its first reference (e.g. the switched controller
            # from theta(0) = 0): that initial transient is a step too.
            result['initial_step'] = m.step_metrics(t[:first], y[:first], float(r[0]),
                                                    t_step=float(t[0]), band=band)
    if 'switching_index' in series:
        result['switching'] = switching_summary(series['switching_index'])
    return _jsonable(result)


def switch_stamps(series: dict[str, Series]) -> list[float]:
    """Stamps of the samples where the forwarded command changes hands, read from the
    bag itself: the selector forwards a controller's float exactly, so the driver of each
    sample is the controller whose own command equals it (exact, unlike log times)."""
    forwarded = series.get('torque_command')
    own = {k.split('/')[0]: dict(zip(v.t, v.v)) for k, v in series.items()
           if k.endswith('/torque_command')}
    if forwarded is None or len(own) < 2:
        return []
    stamps, driver = [], None
    for t, v in zip(forwarded.t, forwarded.v):
        who = [c for c, values in own.items() if values.get(t) == v]
        if len(who) == 1 and who[0] != driver:
            if driver is not None:
                stamps.append(float(t))
            driver = who[0]
    return stamps


def swap_metrics(t, y, r, u, t_switch: float, window: float = 2.0) -> dict:
    """The bump of a controller switch at ``t_switch``: the applied torque at the first
    sample of the new controller minus the one before, and the tracking error it causes
    over the next ``window`` seconds against the error just before."""
    k = int(np.searchsorted(t, t_switch - 1e-9))
    if u is None or not 0 < k < len(t):
        raise BagError(f'no applied torque around the switch at t = {t_switch:g} s')
    after = (t >= t[k]) & (t < t[k] + window)
    err = np.abs(r - y)
    return {'t': float(t[k]), 'torque_before': float(u[k - 1]), 'torque_after': float(u[k]),
            'torque_jump': float(u[k] - u[k - 1]), 'error_before': float(err[k - 1]),
            'max_error_after': float(err[after].max())}


def switching_summary(s: Series) -> dict:
    """Fraction of samples on each gain index, and switches per second."""
    sigma = s.v.astype(int)
    values, counts = np.unique(sigma, return_counts=True)
    span = float(s.t[-1] - s.t[0]) if len(s.t) > 1 else 0.0
    switches = int(np.count_nonzero(np.diff(sigma)))
    return {'fractions': {str(int(v)): float(c) / len(sigma) for v, c in zip(values, counts)},
            'switches': switches, 'switches_per_s': switches / span if span else None}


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


def plot_bag(bag_path: str | Path, png: str | Path, title: str = '') -> Path:
    """Angle with reference, error, torque, voltages: the panels of Breganon 2021 Fig. 9."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    series = load_series(bag_path)
    t, y = series['encoder'].t, series['encoder'].v
    r = on_encoder_grid(series, 'reference')
    extra = [k for k in ('motor_voltages', 'switching_index') if k in series]
    panels = 3 + len(extra)
    fig, ax = plt.subplots(panels, 1, figsize=(8, 2.2 * panels), sharex=True)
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
    else:   # e.g. a bag of only encoder and reference
        ax[2].text(0.5, 0.5, 'no torque topic in this bag', ha='center', va='center',
                   transform=ax[2].transAxes)
    for a, name in zip(ax[3:], extra):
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
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png
