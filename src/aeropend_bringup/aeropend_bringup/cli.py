"""aeropend: the non-ROS chores around the graph (scenarios, metrics, plots).

The subcommands and their options live in one place, :func:`build_parser`
(``aeropend --help``; the docs are generated from it); :func:`main` runs it and turns
errors into one line on stderr and an exit code. Each subcommand imports inside its
function what only it needs (matplotlib, cvxpy, Dask, the replay engine, the
identification), so that ``aeropend --help`` and the light subcommands do not load them.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import yaml
from rclpy.exceptions import ParameterException

from aeropend_control.hinf import DESIGN_NAMES as DESIGN_CHOICES
from aeropend_msgs_util.bag import BagError, BagReader, reindex
from aeropend_msgs_util.oserrors import os_error_text
from aeropend_msgs_util.plausible import REFERENCE_LIMIT

from .bagtools import analysis
from .bagtools.analysis import _jsonable
from .limits import check_sweep, ranged
from .scenario import (
    MODES,
    Live,
    ScenarioError,
    load_scenario,
    run,
    scenario_names,
    with_controller,
)

PAPER_KEYS = (
    ('peak', 'peak', 'rad'),
    ('overshoot_percent', 'overshoot', '%'),
    ('settling_time', 'settling (2 %, after the step)', 's'),
)


def _fmt(x) -> str:
    return '-' if x is None else f'{x:.4g}'


def _print_comparison(metrics: dict, paper: dict) -> None:
    if metrics.get('mismatch', 'none') != 'none':
        print(f'  mismatch: {metrics["mismatch"]}')
    if metrics['kind'] == 'open_loop':
        print(
            f'  open-loop re-evaluation by {metrics["controller"]}: '
            f'{metrics["reevaluated_commands"]} commands, peak |torque| '
            f'{_fmt(metrics["peak_torque"])} N m'
        )
        if 'compared' in metrics:
            print(
                f'  against the recorded torque_command of {metrics["source_bag"]}, on '
                f'{metrics["compared"]} stamps: max |difference| '
                f'{_fmt(metrics["max_abs_difference"])} N m, RMS '
                f'{_fmt(metrics["rms_difference"])} N m'
            )
        return
    if metrics['kind'] == 'swap':
        print(
            f'  {"switch at s":>11s} {"torque before":>14s} {"after":>9s} {"jump":>10s} '
            f'{"% of peak":>9s} {"|e| before":>11s} {"max |e| 2 s after":>18s}'
        )
        for sw in metrics['switches']:
            print(
                f'  {sw["t"]:11.3f} {sw["torque_before"]:14.5f} {sw["torque_after"]:9.5f} '
                f'{sw["torque_jump"]:10.3g} {_fmt(sw["jump_percent_of_peak"]):>9s} '
                f'{sw["error_before"]:11.3g} {sw["max_error_after"]:18.3g}'
            )
    elif metrics['kind'] == 'step':
        step = metrics['step']
        print(f'  {"":34s} {"ours":>10s} {"paper":>10s}')
        for key, label, unit in PAPER_KEYS:
            print(
                f'  {label + " [" + unit + "]":34s} {_fmt(step.get(key)):>10s} '
                f'{_fmt(paper.get(key)):>10s}'
            )
        for key, unit in (
            ('rise_time', 's'),
            ('settling_time_abs', 's'),
            ('steady_state_error', 'rad'),
        ):
            print(f'  {key + " [" + unit + "]":34s} {_fmt(step.get(key)):>10s}')
    else:
        if 'initial_step' in metrics:
            first = metrics['initial_step']
            print(
                f'  initial transient to r = {first["r_final"]:.4f} rad: peak '
                f'{_fmt(first["peak"])} rad, overshoot {_fmt(first["overshoot_percent"])} %'
            )
        print(
            f'  {"step":>4s} {"r [rad]":>8s} {"peak":>8s} {"OS %":>7s} {"settle s":>9s} '
            f'{"sse rad":>10s}'
        )
        for s in metrics['steps']:
            print(
                f'  {s["index"]:>4d} {s["r_final"]:>8.4f} {_fmt(s["peak"]):>8s} '
                f'{_fmt(s["overshoot_percent"]):>7s} {_fmt(s["settling_time"]):>9s} '
                f'{_fmt(s["steady_state_error"]):>10s}'
            )
    if 'switching' in metrics:
        sw = metrics['switching']
        fractions = ', '.join(f'{k}: {v:.3f}' for k, v in sw['fractions'].items())
        print(
            f'  sigma fractions {{{fractions}}}; {sw["switches"]} switches '
            f'({_fmt(sw["switches_per_s"])}/s)'
        )
    if 'peak_torque' in metrics:
        print(f'  peak |torque| {metrics["peak_torque"]:.4g} N m', end='')
    if 'peak_volts' in metrics:
        print(f'; peak voltages {", ".join(f"{v:.4g}" for v in metrics["peak_volts"])} V', end='')
    print()


def _one_line(text) -> str:
    """Put a message on one line (some carry a log tail or a parser's multi-line report)."""
    return '; '.join(line.strip() for line in str(text).splitlines() if line.strip())


def _warn(text: str) -> None:
    print(f'aeropend: warning: {_one_line(text)}', file=sys.stderr)


def _open_bag(path: str) -> BagReader:
    """Open a bag, printing what is wrong with it if it is unfinished."""
    reader = BagReader(path)
    if reader.warning:
        _warn(reader.warning)
    return reader


def cmd_scenarios(args) -> int:
    """List the scenarios with their descriptions."""
    for name in scenario_names():
        sc = load_scenario(name)
        print(f'{name:28s} {sc.description}')
    return 0


def _live(args) -> Live | None:
    if not args.live:
        given = [
            o
            for o, on in (
                ('--host', args.host != '127.0.0.1'),
                ('--port', args.port != 8765),
                ('--wait-for-client', getattr(args, 'wait_for_client', False)),
            )
            if on
        ]
        if given:
            raise ScenarioError(f'{", ".join(given)} without --live')
        return None
    return Live(
        host=args.host, port=args.port, wait_for_client=getattr(args, 'wait_for_client', False)
    )


def cmd_scenario(args) -> int:
    """Run a scenario; write its bag, metrics.json and figure; print its metrics."""
    sc = load_scenario(args.name)
    if args.controller:
        sc = with_controller(sc, args.controller)
    if args.no_viz:
        sc = replace(sc, viz=False)
    out = Path(args.out)
    bag = run(
        sc,
        out,
        mode=args.mode,
        in_process=args.in_process,
        live=_live(args),
        log=functools.partial(print, flush=True),
        remote=tuple(args.remote or ()),
    )
    metrics = analysis.bag_metrics(bag, sc.metrics)
    for warning in metrics['warnings']:
        _warn(warning)
    metrics.update(
        scenario=sc.name,
        mode=args.mode,
        in_process=args.in_process,
        controller=args.controller or _controller_label(sc),
        paper=sc.paper,
    )
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=2))
    analysis.plot_bag(bag, out / 'figure.png', title=sc.description)
    print(f'  bag {bag}, metrics {out / "metrics.json"}, figure {out / "figure.png"}')
    _print_comparison(metrics, sc.paper)
    return 0


COMPARE_SCENARIOS = (
    'breganon-pi-step',
    'breganon-mismatch-gravity',
    'breganon-torque-bias',
    'breganon-staircase-mismatch',
)
COMPARE_CONTROLLERS = ('hinf:published', 'hinf:optimal', 'hinf:integral', 'switched')


def cmd_compare(args) -> int:
    """Every scenario under every controller, one bag each, and the table of them."""
    out = Path(args.out)
    rows = []
    for name in args.scenarios:
        base = load_scenario(name)
        for choice in args.controllers:
            sc = with_controller(base, choice)
            bag = run(
                sc,
                out / f'{name}-{choice.replace(":", "-")}',
                mode='lockstep',
                in_process=args.in_process,
                log=lambda *_: None,
            )
            row = analysis.comparison_row(bag, sc.metrics)
            rows.append(dict(scenario=name, controller=choice, **row))
            print(json.dumps(rows[-1]), flush=True)
    (out / 'comparison.json').write_text(json.dumps(rows, indent=2))
    print(
        f'\n| scenario | controller | peak [rad] | overshoot | 2 % settling | error at the '
        f'end (max, last {analysis.END_WINDOW_S:g} s) | peak torque | peak voltage | '
        f'torque not delivered |\n|{" --- |" * 9}'
    )
    for row in rows:
        settle = 'never' if row['settling_s'] is None else f'{row["settling_s"]:.2f} s'
        print(
            f'| {row["scenario"]} | {row["controller"]} | {row["peak"]:.4f} | '
            f'{row["overshoot_percent"]:.2f} % | {settle} | {row["end_error"]:.2e} rad | '
            f'{_fmt(row["peak_torque"])} N m | {_fmt(row["peak_volts"])} V | '
            f'{_fmt(row["undelivered_s"])} s |'
        )
    return 0


def _controller_label(sc) -> str:
    """``hinf:DESIGN`` / ``switched:GAINS`` of a scenario's (first) controller."""
    name = sc.controllers[0]
    key = 'design' if name == 'hinf' else 'gains'
    return (
        f'{name}:{sc.nodes.get(name, {}).get(key, "published" if name == "hinf" else "designed")}'
    )


def cmd_metrics(args) -> int:
    """Print a bag's metrics; with ``--strict``, exit 1 on warnings."""
    metrics = analysis.bag_metrics(args.bag)
    for warning in metrics['warnings']:
        _warn(warning)
    if args.json:
        print(json.dumps(metrics))
    else:
        _print_comparison(metrics, {})
    return 1 if args.strict and metrics['warnings'] else 0


def cmd_plot(args) -> int:
    """Draw a bag's figure (:func:`analysis.plot_bag`); print the file written."""
    print(analysis.plot_bag(_open_bag(args.bag), args.out, warn=_warn))
    return 0


def cmd_animate(args) -> int:
    """Write a bag's GIF (:func:`animation.animate`); print the file written."""
    from .bagtools.animation import animate

    reader = _open_bag(args.bag)
    out = animate(reader, args.out, fps=args.fps, title=reader.custom_data().get('scenario', ''))
    print(f'  {out}')
    return 0


def cmd_layout(args) -> int:
    """Write a Foxglove layout for a scenario's topics."""
    from .layout import layout_json

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(layout_json(load_scenario(args.scenario)))
    print(f'  {out} (Foxglove: Layouts > Import from file)')
    return 0


def cmd_reindex(args) -> int:
    """Rebuild the summary, indexes and metadata.yaml of an unfinished bag."""
    print(reindex(args.bag))
    return 0


def cmd_identify(args) -> int:
    """Print Breganon 2021's identification from Table 1, by each method."""
    from aeropend_plant.identification import METHODS, TABLE_1, from_peaks
    from aeropend_plant.rig import load_rig

    J = load_rig('breganon2021').J
    (t0, y0), (t1, y1), (t2, y2) = TABLE_1
    print(f'Breganon 2021 Table 1 free swing, J = {J:.6g} kg m^2 (eq. 2.5)')
    print(f'  {"reading":12s} {"a1":>8s} {"a2":>8s} {"b [N m s/rad]":>14s}')
    for method in METHODS:
        ident = from_peaks(t0, y0, t1, y1, t2, y2, J, method=method)
        print(f'  {method:12s} {ident.a1:8.4f} {ident.a2:8.3f} {ident.b:14.5f}')
    print(f'  {"paper":12s} {0.3045:8.4f} {33.257:8.3f} {0.0086:14.5f}')
    return 0


def cmd_design(args) -> int:
    """Print the H∞ designs (a table, or one as JSON) or the switched design."""
    from aeropend_control import hinf
    from aeropend_plant.rig import load_rig

    published_gains = args.controller == 'switched' and args.published
    rig = load_rig(args.rig or ('yamanaka2024' if published_gains else 'breganon2021'))
    if args.controller == 'switched':
        if args.published and rig.name != 'yamanaka2024':
            raise ValueError(
                f'--published holds eq. 15, designed for yamanaka2024; rig '
                f"'{rig.name}' needs our design (drop --published)"
            )
        return _design_switched(args, rig)
    lag = rig.motor_lag if args.motor_lag is None else args.motor_lag
    rows = []
    for name in hinf.DESIGN_NAMES:
        d = hinf.design(name, rig.J, rig.b)
        lagged = (
            {}
            if not lag
            else dict(
                motor_lag=lag, lag_at_top=hinf.lagged_top_figures(d, rig.J, rig.b, rig.k_g, lag)
            )
        )
        step = hinf.linear_step(d, rig.J, rig.b, amplitude=args.amplitude)
        pre = d.prefilter
        rows.append(
            dict(
                design=name,
                gamma=d.gamma,
                norm=hinf.mixed_sensitivity_norm(d, rig.J, rig.b),
                four_block_norm=hinf.four_block_norm(d, rig.J, rig.b),
                A=d.A.tolist(),
                B=d.B.tolist(),
                C=d.C.tolist(),
                D=d.D.tolist(),
                prefilter=None
                if pre is None
                else dict(A=pre.A.tolist(), B=pre.B.tolist(), C=pre.C.tolist(), D=pre.D.tolist()),
                step_peak=step['peak'],
                step_overshoot_percent=step['overshoot_percent'],
                step_u_peak=step['u_peak'],
                **hinf.loop_figures(d, rig.J, rig.b, rig.k_g, motor_lag=lag),
                **lagged,
            )
        )
    if args.json:
        (row,) = [r for r in rows if r['design'] == args.design]
        print(json.dumps(_jsonable(dict(rig=rig.name, **row))))  # K0 of an integrator: null
        return 0
    print(
        f'H-infinity designs for {rig.name} (W1, W2 of eq. 3.16; norm = '
        f'||[W1 S; W2 K S]||inf, 4-block = with the input disturbance (wd = '
        f'{hinf.DISTURBANCE_WEIGHT:g}), both on the true Gn; linear step of '
        f'{args.amplitude:g} rad; margins of Gn K; |GS(0)| in rad per N m)'
    )
    print(
        f'  {"design":10s} {"gamma":>9s} {"norm":>9s} {"4-block":>9s} {"peak":>8s} '
        f'{"OS %":>7s} {"|u| peak":>9s} {"GM dB":>7s} {"PM deg":>7s} {"|S|inf":>7s} '
        f'{"|KS|inf":>7s} {"|GS(0)|":>9s}'
    )
    for r in rows:
        print(
            f'  {r["design"]:10s} {_fmt(r["gamma"]):>9s} {r["norm"]:9.5f} '
            f'{_fmt(r["four_block_norm"]):>9s} {r["step_peak"]:8.4f} '
            f'{r["step_overshoot_percent"]:7.3f} {r["step_u_peak"]:9.4f} '
            f'{r["gain_margin_db"]:7.2f} {r["phase_margin_deg"]:7.2f} {r["S_inf"]:7.3f} '
            f'{r["KS_inf"]:7.3f} {r["GS0"]:9.4g}'
        )
    if lag:
        print(
            f'  margins above with a {lag:g} s thrust lag on Gn (the loop at theta = pi/2); '
            f'at the top (theta = pi) the lag delays the gravity cancellation too:'
        )
        for r in rows:
            top = r['lag_at_top']
            print(
                f'  {r["design"]:10s} '
                + (
                    f'PM {top["phase_margin_deg"]:6.2f} deg, disk +-'
                    f'{top["disk_gain_margin_db"]:.2f} dB, |S|inf {top["S_inf"]:.3f}, '
                    f'delay margin {top["delay_margin_s"]:.4f} s'
                    if top['stable']
                    else f'UNSTABLE: closed-loop pole at {top["slowest_pole"]:+.3f} 1/s'
                )
            )
    return 0


def _design_switched(args, rig) -> int:
    import numpy as np

    from aeropend_control import switched

    if args.published:
        d = switched.published_design(beta=args.beta, theta0=args.theta0 or 0.5236)
    else:
        d = switched.design_for_rig(
            rig, theta0=args.theta0, beta=args.beta, eta=args.eta, eta_x=args.eta_x
        )
    cert = switched.certified_decay_rate(d.vertices, d.gains)
    eig = switched.closed_loop_eigenvalues(d.vertices, d.gains)
    out = dict(
        rig=rig.name,
        gains_source='published' if args.published else 'designed',
        vertices=[{'A': A.tolist(), 'B': B.tolist()} for A, B in d.vertices],
        gains=d.gains.tolist(),
        P=d.P.tolist(),
        beta=d.beta,
        eta=d.eta,
        eta_x=d.eta_x,
        theta0=d.theta0,
        u0=d.u0,
        solver=d.solver,
        status=d.status,
        solve_time_s=d.solve_time_s,
        setup_time_s=d.setup_time_s,
        certified_beta=cert,
        slowest_eigenvalue_real=float(np.max(eig.real)),
    )
    if args.json:
        print(json.dumps(_jsonable(out)))
        return 0
    print(
        f'switched design for {rig.name} ({out["gains_source"]}): beta = {d.beta:g}, '
        f'eta = {d.eta}, eta_x = {d.eta_x}, theta0 = {d.theta0:.4f} rad, u0 = {d.u0:.4f} N m'
    )
    print(
        f'  solver {d.solver} ({d.status}): {_fmt(d.solve_time_s)} s solving, '
        f'{_fmt(d.setup_time_s)} s set-up; certified decay rate {cert:.4f}; slowest '
        f'closed-loop eigenvalue (every vertex x gain) {out["slowest_eigenvalue_real"]:.4f}'
    )
    for i, k in enumerate(d.gains, 1):
        print(f'  K{i} = [{", ".join(f"{v:9.4f}" for v in k)}]')
    return 0


def cmd_sweep(args) -> int:
    """Run the robustness sweep (refused first if absurd) and print its worst cases."""
    from aeropend_control.studies import sweep
    from aeropend_plant.rig import load_rig

    rig = load_rig(args.rig)
    check_sweep(
        (0 if args.no_corners else 64) + args.random,
        args.duration,
        1e-3,
        args.chunk,
        1 if args.scheduler else args.workers,
    )
    if args.resume and not args.out:
        raise sweep.StudyError('--resume continues the study in --out DIR: give --out')
    study = dict(
        n_random=args.random,
        duration=args.duration,
        seed=args.seed,
        corners=not args.no_corners,
        sampling=args.sampling,
        chunk=args.chunk,
    )
    if args.out:
        cases = sweep.run_study(
            rig,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            progress=not args.json,
            **study,
        )
    else:
        if args.scheduler:
            raise sweep.StudyError('--scheduler runs a study: give --out DIR for its table')
        cases = sweep.sweep(rig, workers=args.workers, **study)
    rows = sweep.worst_cases(cases)
    if args.json:
        print(json.dumps(_jsonable(rows)))
        return 0
    print(
        f'robustness sweep on {rig.name}: {len(cases)} runs of {args.duration:g} s '
        f'(64 corners{"" if not args.no_corners else " skipped"}, {args.random} draws'
        f'{", " + args.sampling if args.random else ""}), 2 % band'
    )
    print(
        f'  {"controller":20s} {"u0":8s} {"runs":>5s} {"worst OS %":>11s} {"at":>10s} '
        f'{"worst settle s":>15s} {"unsettled":>9s} {"worst end err":>14s}'
    )
    for r in rows:
        print(
            f'  {r["controller"]:20s} {r["u0"]:8s} {r["runs"]:5d} '
            f'{_fmt(r["worst_overshoot_percent"]):>11s} {r["worst_overshoot_at"]:>10s} '
            f'{_fmt(r["worst_settling_s"]):>15s} {r["unsettled"]:9d} '
            f'{r["worst_final_error"]:14.3g}'
        )
    if args.out:
        print(f'  table {Path(args.out) / sweep.TABLE}, figure {Path(args.out) / sweep.FIGURE}')
    return 0


def cmd_replay(args) -> int:
    """Replay a bag, optionally recording it or serving it live to Foxglove."""
    from aeropend_msgs_util.nodes.replay import replay
    from aeropend_msgs_util.nodes.replay_node import clock_topics

    _live(args)  # (live options without --live)
    clocks = clock_topics(_open_bag(args.bag).topics()) if args.live else []

    def live_bridge(context):
        from rclpy.parameter import Parameter

        from aeropend_msgs_util.nodes.bridge_node import BridgeNode

        # the bag's clock (a scenario's lives in its namespace) is the bridge's sim time
        bridge = BridgeNode(
            context=context,
            cli_args=(['--ros-args', '-r', f'/clock:={clocks[0]}'] if clocks else None),
            parameter_overrides=[
                Parameter('host', value=args.host),
                Parameter('port', value=args.port),
                Parameter('use_sim_time', value=bool(clocks)),
            ],
        )
        print(f'  live: {bridge.url} (Foxglove: Open connection > Foxglove WebSocket)', flush=True)
        bridges.append(bridge)
        return [bridge]

    bridges: list = []
    topics = sorted(_open_bag(args.bag).topics()) if args.live else []

    def watched() -> str | None:
        # (the replayed topics are the bag's; the encoder, where it has one, is what a
        # client watches first)
        (bridge,) = bridges
        missing = bridge.not_served([t for t in topics if not args.topics or t in args.topics])
        if missing is not None:
            return f'the bridge on {missing}'
        encoders = [t for t in topics if t.rsplit('/', 1)[-1] == 'encoder']
        if encoders:
            return None if bridge.watched(encoders[0]) else f'a client on {encoders[0]}'
        return None if bridge.client_subscriptions else 'a client'

    counts = replay(
        args.bag,
        rate=args.rate,
        loop=args.loop,
        topics=args.topics or (),
        start_offset=args.start_offset,
        record=args.record,
        timeout=args.timeout,
        extra_nodes=live_bridge if args.live else None,
        start_when=watched if args.live and args.wait_for_client else None,
    )
    if args.record:
        print(f'  recorded {counts["recorded"]} messages into {args.record}')
    return 0


def cmd_reevaluate(args) -> int:
    """Re-evaluate a bag open loop and print the comparison with the run's commands."""
    from .bagtools.reevaluate import reevaluate

    params = {}
    for item in args.set or ():
        key, eq, value = item.partition('=')
        if not eq or not key.strip():
            raise ValueError(f'--set {item}: not NAME=VALUE (e.g. --set design=optimal)')
        try:
            params[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise ValueError(f'--set {item}: the value is not YAML: {exc}') from None
    from .bagtools.reevaluate import open_loop_comparison

    out = reevaluate(args.bag, args.controller, args.out, rig=args.rig, parameters=params)
    print(
        f'  open-loop re-evaluation by {args.controller} (the plant never felt these '
        f'torques): {out}'
    )
    comparison = open_loop_comparison(out, args.bag)
    for warning in comparison['warnings'][1:]:  # (the first says what open loop means)
        _warn(warning)
    _print_comparison(comparison, {})
    return 0


def cmd_export(args) -> int:
    """Write one CSV per topic of a bag; print the files."""
    from .bagtools.export import export_csv

    for path in export_csv(_open_bag(args.bag), args.csv, warn=_warn):
        print(path)
    return 0


def _checked(convert, valid, what: str):
    """Make an argparse ``type`` that also refuses values outside a range (e.g. ``-3``)."""

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text}: not {what}') from None
        if not valid(value):
            raise argparse.ArgumentTypeError(f'{text}: must be {what}')
        return value

    parse.__name__ = what
    return parse


count = _checked(int, lambda v: v >= 0, 'an integer >= 0')
positive_count = _checked(int, lambda v: v >= 1, 'an integer >= 1')
positive_seconds = _checked(float, lambda v: math.isfinite(v) and v > 0, 'a number > 0')
port_number = _checked(int, lambda v: 0 <= v <= 65535, 'a port number in 0..65535')
non_negative_seconds = _checked(float, lambda v: math.isfinite(v) and v >= 0, 'a number >= 0')


class _Parser(argparse.ArgumentParser):
    """Usage errors on one line, like every other error of the command."""

    def error(self, message: str):
        self.exit(2, f'aeropend: error: {message} (see `{self.prog} --help`)\n')


def _benchmarks() -> Path:
    """Find the repository's benchmarks/ folder.

    It is where `make setup` built from (AEROPEND_ROOT), or above the current folder.
    """
    import os

    for base in filter(None, (os.environ.get('AEROPEND_ROOT'), os.getcwd())):
        for folder in (Path(base), *Path(base).parents):
            if (folder / 'benchmarks' / 'run.py').is_file():
                return folder / 'benchmarks'
    raise ScenarioError(
        'benchmarks/run.py not found: aeropend bench runs from the aeropend '
        'repository (make bench)'
    )


def cmd_bench(args) -> int:
    """Run the repository's benchmarks/run.py with the options given."""
    import importlib.util

    path = _benchmarks() / 'run.py'
    spec = importlib.util.spec_from_file_location('aeropend_benchmarks', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main(
        (['--quick'] if args.quick else [])
        + (['--json'] if args.json else [])
        + ([f'--duration={args.duration}'] if args.duration is not None else [])
    )


def _live_arguments(p) -> None:
    p.add_argument(
        '--live',
        action='store_true',
        help='serve every topic over the Foxglove WebSocket protocol while it runs',
    )
    p.add_argument('--host', default='127.0.0.1', help='--live: address (default this host only)')
    p.add_argument(
        '--port',
        type=port_number,
        default=8765,
        help='--live: TCP port (default 8765; 0: any free port)',
    )


def build_parser() -> argparse.ArgumentParser:
    """Build the ``aeropend`` argument parser, every subcommand with its options.

    The documentation is generated from it; :func:`main` parses with it.

    Returns
    -------
    argparse.ArgumentParser
        Each subcommand's namespace has ``func``, the function that runs it.
    """
    parser = _Parser(prog='aeropend', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('scenarios', help='list the scenarios').set_defaults(func=cmd_scenarios)
    p = sub.add_parser('scenario', help='run a scenario through the ROS graph')
    p.add_argument('name', help='a scenario name (see `aeropend scenarios`) or a YAML file')
    p.add_argument('--out', required=True, help='output folder (bag/, metrics.json, figure.png)')
    p.add_argument('--mode', choices=MODES, default='lockstep')
    p.add_argument(
        '--in-process',
        action='store_true',
        help='all nodes in one process and executor instead of separate processes',
    )
    p.add_argument(
        '--controller',
        default=None,
        metavar='KIND[:DESIGN]',
        help='run it with another controller: hinf[:published|central|optimal|'
        'integral] or switched[:designed|published]',
    )
    p.add_argument('--no-viz', action='store_true', help='without the viz node (no markers)')
    p.add_argument(
        '--remote',
        nargs='+',
        metavar='NODE',
        help='nodes started elsewhere (another host on the domain): the run '
        'prints the command for each and waits for them',
    )
    _live_arguments(p)
    p.add_argument(
        '--wait-for-client',
        action='store_true',
        help='--live: start the loop only once a client has subscribed to the encoder',
    )
    p.set_defaults(func=cmd_scenario)
    p = sub.add_parser('compare', help='scenarios x controllers, and the table of their metrics')
    p.add_argument('--out', required=True, help='output folder (a bag per run, comparison.json)')
    p.add_argument('--scenarios', nargs='+', default=list(COMPARE_SCENARIOS))
    p.add_argument(
        '--controllers',
        nargs='+',
        default=list(COMPARE_CONTROLLERS),
        help='as scenario --controller',
    )
    p.add_argument('--in-process', action='store_true')
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser('metrics', help='step metrics of a recorded bag')
    p.add_argument('bag')
    p.add_argument('--json', action='store_true')
    p.add_argument(
        '--strict',
        action='store_true',
        help='exit 1 if the bag raises warnings (a loop that never moved, an '
        'empty topic, missing encoder samples, lost messages, unfinished)',
    )
    p.set_defaults(func=cmd_metrics)
    p = sub.add_parser(
        'reindex',
        help='rebuild the summary, indexes and metadata.yaml of '
        'an unfinished bag (a killed recorder), as ros2 bag reindex',
    )
    p.add_argument('bag', help='the bag folder')
    p.set_defaults(func=cmd_reindex)
    p = sub.add_parser('plot', help='figure of a recorded bag')
    p.add_argument('bag')
    p.add_argument('--out', required=True)
    p.set_defaults(func=cmd_plot)
    p = sub.add_parser('animate', help='the rig moving, from a bag, as a GIF')
    p.add_argument('bag')
    p.add_argument('--out', required=True, help='the GIF to write (FILE.gif)')
    p.add_argument(
        '--fps',
        type=ranged(
            float, 0, 100, "a GIF's frame delay is in hundredths of a second", lo_open=True
        ),
        default=20.0,
        help='frames per second of sim time (20)',
    )
    p.set_defaults(func=cmd_animate)
    p = sub.add_parser(
        'layout', help="a Foxglove layout for a scenario's topics (3-D panel and plots)"
    )
    p.add_argument('--scenario', default='breganon-pi-step')
    p.add_argument('--out', required=True, help='the layout file to write (.json)')
    p.set_defaults(func=cmd_layout)
    sub.add_parser(
        'identify', help='Breganon 2021 Sec. 2.2 identification from Table 1'
    ).set_defaults(func=cmd_identify)
    p = sub.add_parser('design', help='print a controller design')
    p.add_argument('controller', choices=('hinf', 'switched'))
    p.add_argument(
        '--rig',
        default=None,
        help='default breganon2021 (yamanaka2024 for '
        "switched --published, whose gains are that rig's)",
    )
    p.add_argument(
        '--design',
        choices=DESIGN_CHOICES,
        default='central',
        help='the design --json prints (the table shows all)',
    )
    p.add_argument(
        '--amplitude',
        type=ranged(
            float, 0, REFERENCE_LIMIT, 'a step beyond two turns is no setpoint', lo_open=True
        ),
        default=3.141592653589793,
    )
    p.add_argument('--json', action='store_true', help='the design as one JSON line')
    p.add_argument(
        '--motor-lag',
        type=ranged(float, 0, 1, "the rig's motor_lag range: a propeller, not the rod"),
        default=None,
        metavar='SECONDS',
        help="hinf: margins with a first-order thrust lag (default: the rig's motor_lag, "
        "0: the paper's instant thrust)",
    )
    p.add_argument(
        '--beta',
        type=ranged(float, 1e-6, 1e3, "the switched node's range", lo_open=False),
        default=2.0,
        help='switched: decay rate (Theorem 1)',
    )
    bound = ranged(float, 0, 1e6, "the switched node's range", lo_open=True)
    p.add_argument('--eta', type=bound, default=None, help='switched: eta (Theorem 2)')
    p.add_argument('--eta-x', type=bound, default=None, help='switched: eta_x (Theorem 2)')
    p.add_argument(
        '--theta0',
        type=ranged(float, -math.pi, math.pi, 'an operating point is one place of the rod'),
        default=None,
        help='switched: operating point',
    )
    p.add_argument(
        '--published',
        action='store_true',
        help='switched: the eq. 15 gains (with a P that certifies them)',
    )
    p.set_defaults(func=cmd_design)
    p = sub.add_parser('sweep', help='robustness sweep over the parameter box (ROS-free)')
    p.add_argument('--rig', default='yamanaka2024')
    p.add_argument(
        '--random',
        type=ranged(int, 0, 10**9, 'the work is estimated and refused beyond a day anyway'),
        default=16,
        help='random draws inside the box',
    )
    p.add_argument('--no-corners', action='store_true', help='skip the 64 corners')
    p.add_argument(
        '--duration',
        type=ranged(float, 0, 86400, 'one run longer than a day is no study', lo_open=True),
        default=20.0,
        help='seconds of eq. 17 per run',
    )
    p.add_argument(
        '--seed', type=ranged(int, 0, 2**63 - 1, "numpy's seeds are non-negative"), default=0
    )
    p.add_argument(
        '--sampling',
        choices=('uniform', 'lhs'),
        default='uniform',
        help='random draws: independent uniform ones, or a Latin hypercube',
    )
    p.add_argument(
        '--workers',
        type=ranged(int, 1, 256, 'processes beyond the cores only share them'),
        default=2,
        help='local processes',
    )
    p.add_argument(
        '--scheduler', metavar='ADDRESS', help='run the chunks on a Dask cluster (tcp://host:8786)'
    )
    p.add_argument(
        '--chunk',
        type=ranged(int, 1, 10**6, 'a batch holds every sample of its cases'),
        default=2000,
        help='cases simulated together, per task (2000)',
    )
    p.add_argument('--out', help='folder for the table (sweep.csv) and figure (sweep.png)')
    p.add_argument(
        '--resume', action='store_true', help='continue the study whose partial table is in --out'
    )
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser('replay', help='publish a bag with its recorded timing')
    p.add_argument('bag')
    p.add_argument(
        '--rate',
        type=ranged(
            float, 0, 1000, "beyond 1000 a 1 kHz bag's samples are under 1 us apart", lo_open=True
        ),
        default=1.0,
    )
    p.add_argument('--loop', action='store_true')
    p.add_argument(
        '--timeout',
        type=ranged(float, 0, 365 * 86400, 'a year is no timeout', lo_open=True),
        default=None,
        help='stop after this long [s]',
    )
    p.add_argument('--topics', nargs='+', help='replay only these topics')
    p.add_argument(
        '--start-offset', type=non_negative_seconds, default=0.0, help='seconds into the bag'
    )
    p.add_argument('--record', help='record what the replay publishes into this bag folder')
    _live_arguments(p)
    p.add_argument(
        '--wait-for-client',
        action='store_true',
        help='--live: start the replay only once a client has subscribed (to the encoder, '
        'where the bag has one)',
    )
    p.set_defaults(func=cmd_replay)
    p = sub.add_parser(
        'reevaluate',
        help="feed a bag's encoder and reference to a "
        'controller, open loop, and record what it would command',
    )
    p.add_argument('bag')
    p.add_argument('--controller', choices=('hinf', 'switched'), required=True)
    p.add_argument('--out', required=True)
    p.add_argument('--rig', help="the bag's rig (default: from its metadata)")
    p.add_argument(
        '--set', nargs='+', metavar='NAME=VALUE', help='controller parameters, e.g. design=optimal'
    )
    p.set_defaults(func=cmd_reevaluate)
    p = sub.add_parser('export', help='one CSV per topic')
    p.add_argument('bag')
    p.add_argument('--csv', required=True, help='output folder')
    p.set_defaults(func=cmd_export)
    p = sub.add_parser(
        'bench',
        help="the loop's speed against a bare rclpy chain, and the "
        'other benchmark figures (benchmarks/run.py)',
    )
    p.add_argument('--quick', action='store_true', help='10 s realtime runs, fewer steps')
    p.add_argument('--json', action='store_true', help='only the final JSON line')
    p.add_argument(
        '--duration',
        type=ranged(float, 1, 3600, 'under a second measures start-up; an hour shows any drift'),
        help='seconds of each realtime run (60)',
    )
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``aeropend`` with ``argv`` (default ``sys.argv[1:]``).

    Bad input (a missing or corrupt bag, a bad path, an unwritable folder, a bad value) is
    one line on stderr, ``aeropend: error: <path or value>: <reason>``; so is a run that
    fails (a scenario that stalls, a node that dies).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program's name.

    Returns
    -------
    int
        The exit code: 0; 1 for a run that failed (and ``metrics --strict`` on a bag
        with warnings); 2 for bad input; 130 for Ctrl-C.
    """
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, BagError, ValueError, ParameterException) as exc:
        # bad input: a bag, a path, a value (BagError and CdrError are ValueErrors)
        print(f'aeropend: error: {_one_line(exc)}', file=sys.stderr)
        return 2
    except OSError as exc:  # a path that cannot be read or written, named
        print(f'aeropend: error: {_one_line(os_error_text(exc))}', file=sys.stderr)
        return 2
    except RuntimeError as exc:  # a run that failed
        print(f'aeropend: error: {_one_line(exc)}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
