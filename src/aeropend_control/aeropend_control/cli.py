"""aeropend: the non-ROS chores around the graph (scenarios, metrics, plots).

    aeropend scenarios
    aeropend scenario NAME --out DIR [--mode lockstep|realtime] [--in-process]
    aeropend metrics BAG
    aeropend plot BAG --out PNG
    aeropend identify
    aeropend design hinf [--rig RIG] [--json [--design published|central|optimal]]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from aeropend_msgs_util.bag import BagError

from . import analysis
from .scenario import MODES, ScenarioError, load_scenario, run, scenario_names

PAPER_KEYS = (('peak', 'peak', 'rad'), ('overshoot_percent', 'overshoot', '%'),
              ('settling_time', 'settling (2 %, after the step)', 's'))


def _fmt(x) -> str:
    return '-' if x is None else f'{x:.4g}'


def _print_comparison(metrics: dict, paper: dict) -> None:
    if metrics['kind'] == 'step':
        step = metrics['step']
        print(f"  {'':34s} {'ours':>10s} {'paper':>10s}")
        for key, label, unit in PAPER_KEYS:
            print(f'  {label + " [" + unit + "]":34s} {_fmt(step.get(key)):>10s} '
                  f'{_fmt(paper.get(key)):>10s}')
        for key, unit in (('rise_time', 's'), ('settling_time_abs', 's'),
                          ('steady_state_error', 'rad')):
            print(f'  {key + " [" + unit + "]":34s} {_fmt(step.get(key)):>10s}')
    else:
        print(f"  {'step':>4s} {'r [rad]':>8s} {'peak':>8s} {'OS %':>7s} {'settle s':>9s} "
              f"{'sse rad':>10s}")
        for s in metrics['steps']:
            print(f"  {s['index']:>4d} {s['r_final']:>8.4f} {_fmt(s['peak']):>8s} "
                  f"{_fmt(s['overshoot_percent']):>7s} {_fmt(s['settling_time']):>9s} "
                  f"{_fmt(s['steady_state_error']):>10s}")
    if 'peak_torque' in metrics:
        print(f"  peak |torque| {metrics['peak_torque']:.4g} N m", end='')
    if 'peak_volts' in metrics:
        print(f"; peak voltages {', '.join(f'{v:.4g}' for v in metrics['peak_volts'])} V",
              end='')
    print()


def cmd_scenarios(args) -> int:
    for name in scenario_names():
        sc = load_scenario(name)
        print(f'{name:28s} {sc.description}')
    return 0


def cmd_scenario(args) -> int:
    sc = load_scenario(args.name)
    out = Path(args.out)
    bag = run(sc, out, mode=args.mode, in_process=args.in_process)
    metrics = analysis.bag_metrics(bag, sc.metrics)
    metrics.update(scenario=sc.name, mode=args.mode, in_process=args.in_process,
                   paper=sc.paper)
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=2))
    analysis.plot_bag(bag, out / 'figure.png', title=sc.description)
    print(f'  bag {bag}, metrics {out / "metrics.json"}, figure {out / "figure.png"}')
    _print_comparison(metrics, sc.paper)
    return 0


def cmd_metrics(args) -> int:
    metrics = analysis.bag_metrics(args.bag)
    if args.json:
        print(json.dumps(metrics))
    else:
        _print_comparison(metrics, {})
    return 0


def cmd_plot(args) -> int:
    print(analysis.plot_bag(args.bag, args.out))
    return 0


def cmd_identify(args) -> int:
    from aeropend_plant.identification import METHODS, TABLE_1, from_peaks
    from aeropend_plant.rig import load_rig
    J = load_rig('breganon2021').J
    (t0, y0), (t1, y1), (t2, y2) = TABLE_1
    print(f'Breganon 2021 Table 1 free swing, J = {J:.6g} kg m^2 (eq. 2.5)')
    print(f"  {'reading':12s} {'a1':>8s} {'a2':>8s} {'b [N m s/rad]':>14s}")
    for method in METHODS:
        ident = from_peaks(t0, y0, t1, y1, t2, y2, J, method=method)
        print(f'  {method:12s} {ident.a1:8.4f} {ident.a2:8.3f} {ident.b:14.5f}')
    print(f"  {'paper':12s} {0.3045:8.4f} {33.257:8.3f} {0.0086:14.5f}")
    return 0


def cmd_design(args) -> int:
    from aeropend_plant.rig import load_rig

    from . import hinf
    rig = load_rig(args.rig)
    rows = []
    for name in ('published', 'central', 'optimal'):
        d = hinf.design(name, rig.J, rig.b)
        step = hinf.linear_step(d, rig.J, rig.b, amplitude=args.amplitude)
        rows.append(dict(design=name, gamma=d.gamma,
                         norm=hinf.mixed_sensitivity_norm(d, rig.J, rig.b),
                         A=d.A.tolist(), B=d.B.tolist(), C=d.C.tolist(), D=d.D.tolist(),
                         step_peak=step['peak'], step_overshoot_percent=step['overshoot_percent'],
                         step_u_peak=step['u_peak']))
    if args.json:
        (row,) = [r for r in rows if r['design'] == args.design]
        print(json.dumps(dict(rig=rig.name, **row)))
        return 0
    print(f'H-infinity designs for {rig.name} (W1, W2 of eq. 3.16; norm = '
          f'||[W1 S; W2 K S]||inf on the true Gn; linear step of {args.amplitude:g} rad)')
    print(f"  {'design':10s} {'gamma':>9s} {'norm':>9s} {'peak':>8s} {'OS %':>7s} {'|u| peak':>9s}")
    for r in rows:
        print(f"  {r['design']:10s} {_fmt(r['gamma']):>9s} {r['norm']:9.5f} {r['step_peak']:8.4f} "
              f"{r['step_overshoot_percent']:7.3f} {r['step_u_peak']:9.4f}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='aeropend', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('scenarios', help='list the scenarios').set_defaults(func=cmd_scenarios)
    p = sub.add_parser('scenario', help='run a scenario through the ROS graph')
    p.add_argument('name', help='a scenario name (see `aeropend scenarios`) or a YAML file')
    p.add_argument('--out', required=True, help='output folder (bag/, metrics.json, figure.png)')
    p.add_argument('--mode', choices=MODES, default='lockstep')
    p.add_argument('--in-process', action='store_true',
                   help='all nodes in one process and executor instead of separate processes')
    p.set_defaults(func=cmd_scenario)
    p = sub.add_parser('metrics', help='step metrics of a recorded bag')
    p.add_argument('bag')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_metrics)
    p = sub.add_parser('plot', help='figure of a recorded bag')
    p.add_argument('bag')
    p.add_argument('--out', required=True)
    p.set_defaults(func=cmd_plot)
    sub.add_parser('identify', help='Breganon 2021 Sec. 2.2 identification from Table 1'
                   ).set_defaults(func=cmd_identify)
    p = sub.add_parser('design', help='print a controller design')
    p.add_argument('controller', choices=('hinf',))
    p.add_argument('--rig', default='breganon2021')
    p.add_argument('--design', choices=('published', 'central', 'optimal'), default='central',
                   help='the design --json prints (the table shows all three)')
    p.add_argument('--amplitude', type=float, default=3.141592653589793)
    p.add_argument('--json', action='store_true', help='the design as one JSON line')
    p.set_defaults(func=cmd_design)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, BagError, ValueError) as exc:
        print(f'aeropend: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
