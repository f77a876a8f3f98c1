"""aeropend: the non-ROS chores around the graph (scenarios, metrics, plots).

    aeropend scenarios
    aeropend scenario NAME --out DIR [--mode lockstep|realtime] [--in-process]
    aeropend metrics BAG
    aeropend plot BAG --out PNG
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
