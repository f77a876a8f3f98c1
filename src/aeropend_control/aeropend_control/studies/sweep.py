"""Robustness sweep (ROS-free batch study, Yamanaka 2024 Sec. 2 intervals).

The nonlinear plant (eq. 1) at every corner of the parameter box L1, L2, m1, m2, I, b
(2^6 = 64 corners) and at N random draws inside it, each under every controller:

- ``switched-published``: eq. 15 gains, for each of the three u0 values (nominal eq. 16,
  u0min = 0.0397, u0max = 0.1047 N·m);
- ``switched-designed``: gains from our LMI design on the same polytope, same three u0;
- ``hinf``: feedback linearization with the *nominal* k_g plus the central H∞ controller
  designed for the nominal J, b (Breganon's weights), for the single-propeller rig;
- ``hinf-integral``: the same with the integral H∞ design (``hinf.integral_design``,
  its reference prefilter included).

The controllers are designed for the nominal rig and do not know the corner they run on.
Each run starts at rest at the first reference (so the initial transient, reported by the
scenarios, does not mask the robustness question) and follows eq. 17 for ``duration``
seconds; the table gives the worst overshoot and 2 % settling time over the reference
steps, and the worst error at the end of a segment.
"""

from __future__ import annotations

import itertools
import math
import socket
import sys
from collections.abc import Set
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from urllib.parse import urlsplit

import numpy as np

from aeropend_plant.rig import Rig, rig_from_params

from .. import hinf, switched
from ..metrics import profile_metrics
from ..reference import EQ17, make_profile
from ..simulation import batch, simulate

UNCERTAIN = ('L1', 'L2', 'm1', 'm2', 'I', 'b')


def corner_rigs(rig: Rig) -> list[Rig]:
    """Return the 2^6 corners of the parameter box (``*_range`` of the rig file)."""
    out = []
    for ends in itertools.product((0, 1), repeat=len(UNCERTAIN)):
        params = dict(rig.params, name=f'{rig.name}-corner', model=rig.model)
        for key, end in zip(UNCERTAIN, ends, strict=True):
            params[key] = params[f'{key}_range'][end]
        out.append(rig_from_params(params))
    return out


SAMPLINGS = ('uniform', 'lhs')


def random_rigs(rig: Rig, n: int, seed: int = 0, sampling: str = 'uniform') -> list[Rig]:
    """Return ``n`` rigs with parameters drawn inside the box.

    ``uniform``: independent draws, numpy's default generator; ``lhs``: a Latin hypercube
    (scipy.stats.qmc: each parameter's range cut into n equal strata, one draw in each; for
    large studies it covers the six dimensions evenly with no clusters or holes).
    """
    if sampling not in SAMPLINGS:
        raise ValueError(f'sampling must be one of {SAMPLINGS}, got {sampling!r}')
    if sampling == 'lhs':
        from scipy.stats import qmc

        unit = qmc.LatinHypercube(d=len(UNCERTAIN), seed=seed).random(n) if n else []
    else:
        rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        params = dict(rig.params, name=f'{rig.name}-draw', model=rig.model)
        for j, key in enumerate(UNCERTAIN):
            lo, hi = params[f'{key}_range']
            params[key] = (
                float(lo + unit[i][j] * (hi - lo))
                if sampling == 'lhs'
                else float(rng.uniform(lo, hi))
            )
        out.append(rig_from_params(params))
    return out


def cases(
    rig: Rig, n_random: int = 0, seed: int = 0, corners: bool = True, sampling: str = 'uniform'
) -> list[tuple[str, Rig]]:
    """Return the study's plants, labelled: ``corner i`` (the 64 corners), then ``draw i``."""
    if rig.model != 'counterweight':
        raise ValueError(
            f"the sweep needs a rig with parameter intervals (yamanaka2024), got '{rig.name}'"
        )
    plants = [(f'corner {i}', r) for i, r in enumerate(corner_rigs(rig))] if corners else []
    return plants + [
        (f'draw {i}', r) for i, r in enumerate(random_rigs(rig, n_random, seed, sampling))
    ]


U0S = (('nominal', None), ('u0min', switched.U0_MIN), ('u0max', switched.U0_MAX))
CONTROLLERS = ('switched-published', 'switched-designed', 'hinf', 'hinf-integral')
_HINF = {'hinf': 'central', 'hinf-integral': 'integral'}
_designs: dict = {}  # filled by sweep() before the pool forks; workers inherit it


def make_controller(name: str, u0: float | None, nominal: Rig, dt: float):
    """Return a fresh controller ``name`` of :data:`CONTROLLERS`, designed for ``nominal``."""
    if name in _HINF:  # feedback linearization with the nominal k_g
        return hinf.FeedbackLinearizedHinf(
            hinf.design(_HINF[name], nominal.J, nominal.b), nominal.k_g, dt
        )
    if name not in _designs:
        _designs[name] = (
            switched.published_design()
            if name == 'switched-published'
            else switched.design_for_rig(nominal)
        )
    return switched.SwitchedController(_designs[name], u0=u0, dt=dt)


def setups(names: tuple[str, ...] = CONTROLLERS) -> list[tuple[str, str, float | None]]:
    """Return ``(controller, u0 label, u0)`` of each controller set-up.

    The switched ones with each of the three u0 values, the H-infinity ones once.
    """
    return [
        (name, lab, u0)
        for name in names
        for lab, u0 in (U0S if name not in _HINF else (('-', None),))
    ]


@dataclass(frozen=True)
class Case:
    """One plant under one controller set-up: its metrics (:func:`case_metrics`)."""

    controller: str
    u0: str
    corner: str  # the case's label: 'corner i' or 'draw i'
    overshoot: float | None
    settling: float | None
    final_error: float
    parameters: tuple[float, ...] = ()  # the plant's UNCERTAIN values, in that order


def eq17_profile(duration: float):
    """Eq. 17 up to ``duration``, and the angle it starts at."""
    times, values, initial = EQ17
    keep = [i for i, t in enumerate(times) if t < duration]
    return make_profile([times[i] for i in keep], [values[i] for i in keep], initial), initial


def case_metrics(t, theta, r) -> tuple[float | None, float | None, float]:
    """Return the worst overshoot and 2 % settling time, and the worst segment-end error.

    Over the reference steps; settling None: a step that never settles.
    """
    steps = profile_metrics(t, theta, r, band=0.02)
    over = [s['overshoot_percent'] for s in steps]
    settle = [s['settling_time'] for s in steps]
    ends = [abs(r[i - 1] - theta[i - 1]) for i in list(np.flatnonzero(np.diff(r)) + 1) + [len(t)]]
    return (
        max(over) if over else None,
        None if any(s is None for s in settle) else (max(settle) if settle else None),
        float(max(ends)),
    )


def _parameters(rig: Rig) -> tuple[float, ...]:
    return tuple(float(rig.params[k]) for k in UNCERTAIN)


def _run(job) -> Case:
    """One case, one at a time: the reference the batch engine is held to."""
    name, u0_label, u0, nominal, rig, duration, dt, label = job
    profile, initial = eq17_profile(duration)
    controller = make_controller(name, u0, nominal, dt)
    res = simulate(rig, controller, profile.value, duration, dt, theta_init=initial)
    return Case(
        name, u0_label, label, *case_metrics(res.t, res.theta, res.r), parameters=_parameters(rig)
    )


def run_chunk(job) -> list[Case]:
    """Run a chunk of cases under one controller set-up, as one batch (``batch.simulate``).

    ``controller`` is a fresh one-case controller designed for the nominal rig; every case
    gets its own copy of its state.
    """
    controller, name, u0_label, plants, duration, dt = job
    profile, initial = eq17_profile(duration)
    res = batch.simulate(
        batch.RigArrays.of([r for _, r in plants]),
        batch.batch_controller(controller, len(plants)),
        profile.value,
        duration,
        dt,
        theta_init=initial,
    )
    return [
        Case(
            name,
            u0_label,
            label,
            *case_metrics(res.t, res.theta[i], res.r),
            parameters=_parameters(rig),
        )
        for i, (label, rig) in enumerate(plants)
    ]


def chunk_jobs(
    rig: Rig,
    plants: list[tuple[str, Rig]],
    duration: float,
    dt: float,
    names: tuple[str, ...] = CONTROLLERS,
    chunk: int = 2000,
    done: Set[tuple[str, str, str]] = frozenset(),
) -> list[tuple]:
    """Return the study as ``run_chunk`` jobs.

    Every set-up × chunks of at most ``chunk`` of the plants not ``done`` yet
    (``(controller, u0, label)``). The controllers are designed here, once; a job carries
    its own (a Dask worker on another machine has no designs).
    """
    if chunk < 1:
        raise ValueError(f'chunk must be >= 1, got {chunk}')
    jobs = []
    for name, u0_label, u0 in setups(names):
        todo = [(label, r) for label, r in plants if (name, u0_label, label) not in done]
        if not todo:
            continue
        controller = make_controller(name, u0, rig, dt)
        for i in range(0, len(todo), chunk):
            jobs.append((controller, name, u0_label, todo[i : i + chunk], duration, dt))
    return jobs


def sweep(
    rig: Rig,
    n_random: int = 0,
    duration: float = 20.0,
    dt: float = 1e-3,
    seed: int = 0,
    workers: int = 2,
    corners: bool = True,
    names: tuple[str, ...] = CONTROLLERS,
    sampling: str = 'uniform',
    engine: str = 'batch',
    chunk: int = 2000,
) -> list[Case]:
    """Run every controller × u0 × (64 corners + n_random draws).

    In ``workers`` local processes: ``engine='batch'`` a chunk of cases at a time
    (``run_chunk``), or ``'per-case'`` one at a time (``_run``, the reference). For a
    table, a cluster and ``--resume``, see :func:`run_study`.
    """
    plants = cases(rig, n_random, seed, corners, sampling)
    if engine == 'per-case':
        for name in names:  # design once, here, so forked workers inherit the designs
            if name not in _HINF:
                make_controller(name, None, rig, dt)
        jobs = [
            (name, lab, u0, rig, plant, duration, dt, label)
            for name, lab, u0 in setups(names)
            for label, plant in plants
        ]
        if workers > 1 and len(jobs) > 1:
            import multiprocessing

            with ProcessPoolExecutor(
                workers, mp_context=multiprocessing.get_context('fork')
            ) as pool:
                return list(pool.map(_run, jobs, chunksize=4))
        return [_run(j) for j in jobs]
    if engine != 'batch':
        raise ValueError(f"engine must be 'batch' or 'per-case', got {engine!r}")
    return sorted_cases(
        c
        for cs in _map(run_chunk, chunk_jobs(rig, plants, duration, dt, names, chunk), workers)
        for c in cs
    )


def _map(fn, jobs, workers: int):
    if workers > 1 and len(jobs) > 1:
        import multiprocessing

        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('fork')) as pool:
            return list(pool.map(fn, jobs))
    return [fn(j) for j in jobs]


def _order(case: Case) -> tuple:
    setup = [(n, lab) for n, lab, _ in setups()]
    kind, _, index = case.corner.partition(' ')
    key = (case.controller, case.u0)
    return (
        setup.index(key) if key in setup else len(setup),
        key,
        kind != 'corner',
        int(index) if index.isdigit() else index,
    )


def _settling(case: Case) -> float:
    # (a sort key for cases that all settled: unsettled ones are picked out first)
    return math.inf if case.settling is None else case.settling


def sorted_cases(items) -> list[Case]:
    """Cases in the study's order: set-up, then corners, then draws, by number."""
    return sorted(items, key=_order)


def worst_cases(cases: list[Case]) -> list[dict]:
    """Per controller and u0: worst overshoot, settling and final error, and where."""
    rows = []
    keys = sorted({(c.controller, c.u0) for c in cases})
    for key in keys:
        group = [c for c in cases if (c.controller, c.u0) == key]
        worst_os = max(group, key=lambda c: -1 if c.overshoot is None else c.overshoot)
        unsettled = [c for c in group if c.settling is None]
        worst_st = unsettled[0] if unsettled else max(group, key=_settling)
        worst_err = max(group, key=lambda c: c.final_error)
        rows.append(
            dict(
                controller=key[0],
                u0=key[1],
                runs=len(group),
                worst_overshoot_percent=worst_os.overshoot,
                worst_overshoot_at=worst_os.corner,
                worst_settling_s=worst_st.settling,
                worst_settling_at=worst_st.corner,
                unsettled=len(unsettled),
                worst_final_error=worst_err.final_error,
            )
        )
    return rows


# -- a study on disk: the table, --resume, a cluster -------------------------------------

TABLE = 'sweep.csv'
STUDY = 'study.json'
FIGURE = 'sweep.png'
COLUMNS = (
    'case',
    *UNCERTAIN,
    'controller',
    'u0',
    'overshoot_percent',
    'settling_s',
    'final_error',
)


class StudyError(ValueError):
    """A study that cannot be written, resumed or run as asked (said in one line)."""


def _cell(v) -> str:
    return '' if v is None else repr(v) if isinstance(v, float) else str(v)


def _row(case: Case) -> list[str]:
    return [
        case.corner,
        *map(_cell, case.parameters),
        case.controller,
        case.u0,
        _cell(case.overshoot),
        _cell(case.settling),
        _cell(case.final_error),
    ]


def read_table(path) -> list[Case]:
    """Return the cases of a table written by :func:`run_study`, complete or partial.

    A partial table is one of a study that was stopped: each chunk's rows go out in one
    write, and a last line cut short by a kill is dropped, its case run again.
    """
    import csv
    from pathlib import Path

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise StudyError(f'{path}: cannot read the table: {exc.strerror}') from None
    if text and not text.endswith('\n'):  # a write cut short: its last line is not whole
        text = text[: text.rfind('\n') + 1]
    import io

    rows = list(csv.reader(io.StringIO(text, newline='')))
    if not rows or tuple(rows[0]) != COLUMNS:
        raise StudyError(f'{path}: not a sweep table (its header is not {",".join(COLUMNS)})')
    out = []
    n = len(UNCERTAIN)
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(COLUMNS):
            raise StudyError(f'{path}: line {i} has {len(row)} cells, not {len(COLUMNS)}')
        try:
            # overshoot and settling may be empty (None: no step, or one never settles);
            # the final error is always a number
            num = [None if c == '' else float(c) for c in row[n + 3 : n + 5]]
            out.append(
                Case(
                    row[n + 1],
                    row[n + 2],
                    row[0],
                    num[0],
                    num[1],
                    float(row[n + 5]),
                    tuple(float(c) for c in row[1 : n + 1]),
                )
            )
        except ValueError:
            raise StudyError(f'{path}: line {i} holds a cell that is not a number') from None
    return out


def _write_table(path, cases: list[Case]) -> None:
    import csv

    tmp = path.with_suffix('.tmp')
    with tmp.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(_row(c) for c in cases)
    tmp.replace(path)


def check_reachable(address: str, timeout: float = 5.0) -> None:
    """Raise OSError at once when nothing listens at a ``tcp://host:port`` address.

    A refused connection is known in a millisecond; the Dask client waits out its whole
    timeout before it says so).
    """
    parts = urlsplit(address if '://' in address else f'tcp://{address}')
    if parts.scheme not in ('tcp', 'tls') or not parts.hostname:
        return  # (another transport: the client judges it)
    with socket.create_connection((parts.hostname, parts.port or 8786), timeout=timeout):
        pass


def _executor(workers: int, scheduler: str | None):
    """Return what runs the chunks, and the Dask client if any.

    A Dask cluster (``scheduler``: its address), ``workers`` local processes, or this
    process.
    """
    if scheduler:
        try:
            from distributed import Client

            check_reachable(scheduler)  # (refused: at once, where the client waits 30 s)
            client = Client(scheduler, timeout='30s')
        except (OSError, TimeoutError, ValueError) as exc:
            raise StudyError(
                f'--scheduler {scheduler}: cannot reach the Dask scheduler: {exc}'
            ) from None
        return client.get_executor(pure=False), client
    if workers > 1:
        # fork: a spawned worker would run the `aeropend` script (it has no main guard)
        import multiprocessing

        return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('fork')), None
    return None, None


def _close(executor, client) -> None:
    """Cancel the pending chunks and close the cluster's client.

    A chunk already running in a local process finishes first: the interpreter waits for
    its workers.
    """
    if executor is not None:
        try:
            executor.shutdown(wait=False, cancel_futures=True)
        except TypeError:  # Dask's executor has no cancel_futures
            executor.shutdown(wait=False)
    if client is not None:
        client.close()


def run_study(
    rig: Rig,
    out_dir,
    *,
    n_random: int = 0,
    seed: int = 0,
    sampling: str = 'uniform',
    corners: bool = True,
    duration: float = 20.0,
    dt: float = 1e-3,
    names: tuple[str, ...] = CONTROLLERS,
    chunk: int = 2000,
    workers: int = 2,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = True,
    figure: bool = True,
) -> list[Case]:
    """Run the sweep as a study in ``out_dir``.

    ``sweep.csv`` (a row per case and set-up: its
    parameters and metrics), ``study.json`` (what was asked, so ``resume`` continues the
    same study) and ``sweep.png`` (:func:`plot_study`). Chunks of cases run on a Dask
    cluster, local processes or here; each finished chunk's rows are appended at once, so
    a stopped study resumes from its table. The table ends sorted in the study's order:
    the same bytes whatever the chunking, the workers or the cluster.
    """
    import json
    from concurrent.futures import as_completed
    from pathlib import Path

    out = Path(out_dir)
    study = dict(
        rig=rig.name,
        n_random=n_random,
        seed=seed,
        sampling=sampling,
        corners=corners,
        duration=duration,
        dt=dt,
        controllers=list(names),
    )
    table, meta = out / TABLE, out / STUDY
    # (the cluster first: a scheduler that cannot be reached leaves no study behind)
    executor, client = _executor(workers, scheduler)
    try:
        out.mkdir(parents=True, exist_ok=True)
        done: list[Case] = []
        if table.exists() or meta.exists():
            if not resume:
                raise StudyError(
                    f'{out}: holds a study already; --resume continues it, or give another --out'
                )
            try:
                previous = json.loads(meta.read_text())
            except (OSError, ValueError):
                raise StudyError(
                    f'{meta}: missing or not JSON: cannot tell which study {table} belongs to'
                ) from None
            if previous != study:
                raise StudyError(
                    f'{out}: holds another study ({previous}); --resume runs the same one'
                )
            done = read_table(table) if table.exists() else []
        meta.write_text(json.dumps(study, indent=1) + '\n')
        if not table.exists():
            _write_table(table, [])
    except (OSError, StudyError) as exc:
        _close(executor, client)
        if isinstance(exc, StudyError):
            raise
        raise StudyError(f'{out}: {exc.strerror}') from None
    plants = cases(rig, n_random, seed, corners, sampling)
    keys = {(n, lab) for n, lab, _ in setups(names)}
    done = [c for c in done if (c.controller, c.u0) in keys]
    jobs = chunk_jobs(
        rig,
        plants,
        duration,
        dt,
        names,
        chunk,
        done={(c.controller, c.u0, c.corner) for c in done},
    )
    total = len(plants) * len(keys)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=total,
            initial=len(done),
            unit='case',
            desc='sweep',
            file=sys.stderr,
            smoothing=0.05,
        )
    results = list(done)
    try:
        import csv
        import io

        if done:  # (a cut last line dropped: the table holds whole rows only)
            _write_table(table, done)
        with table.open('a', newline='') as f:

            def take(chunk_cases):
                rows = io.StringIO(newline='')
                csv.writer(rows).writerows(_row(c) for c in chunk_cases)
                f.write(rows.getvalue())  # one write per chunk
                f.flush()
                results.extend(chunk_cases)
                if bar is not None:
                    bar.update(len(chunk_cases))

            if executor is None or not jobs:
                for job in jobs:
                    take(run_chunk(job))
            else:
                futures = [executor.submit(run_chunk, job) for job in jobs]
                for future in as_completed(futures):
                    take(future.result())
    finally:
        _close(executor, client)
        if bar is not None:
            bar.close()
    results = sorted_cases(results)
    _write_table(table, results)
    if figure:
        plot_study(
            results,
            out / FIGURE,
            title=f'{rig.name}: {len(plants)} plants, {duration:g} s of eq. 17',
        )
    return results


def plot_study(cases_: list[Case], png, title: str = '') -> None:
    """Plot the worst overshoot, settling time and final error per controller set-up.

    Their distributions, the worst case of each marked and named; cases that never settle
    are counted.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    order = [k for k in dict.fromkeys((c.controller, c.u0) for c in cases_)]
    labels = [f'{n}\n{u}' if u != '-' else n for n, u in order]
    fig, axes = plt.subplots(3, 1, figsize=(11, 10), sharex=True)
    metrics = (
        ('overshoot', 'worst overshoot [%]', False),
        ('settling', 'worst 2 % settling [s]', False),
        ('final_error', 'worst error at a segment end [rad]', True),
    )
    for ax, (field, ylabel, log) in zip(axes, metrics, strict=True):
        for x, key in enumerate(order, start=1):
            group = [c for c in cases_ if (c.controller, c.u0) == key]
            values = [getattr(c, field) for c in group if getattr(c, field) is not None]
            if values:
                ax.boxplot(
                    [values],
                    positions=[x],
                    widths=0.6,
                    showfliers=True,
                    flierprops=dict(markersize=2, alpha=0.4),
                )
                worst = max(
                    group,
                    key=lambda c: -math.inf if getattr(c, field) is None else getattr(c, field),
                )
                ax.plot([x], [getattr(worst, field)], 'rx', markersize=8)
                ax.annotate(
                    worst.corner,
                    (x, getattr(worst, field)),
                    fontsize=7,
                    xytext=(4, 2),
                    textcoords='offset points',
                    color='r',
                )
            missing = len(group) - len(values)
            if missing and field == 'settling':
                ax.annotate(
                    f'{missing} never settle',
                    (x, 0),
                    fontsize=7,
                    ha='center',
                    xytext=(0, -12),
                    textcoords='offset points',
                    color='purple',
                    xycoords=('data', 'axes fraction'),
                )
        ax.set_ylabel(ylabel)
        if log:
            ax.set_yscale('log')
        ax.grid(alpha=0.3)
    axes[-1].set_xticks(range(1, len(order) + 1), labels, fontsize=8)
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
