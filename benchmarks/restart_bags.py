"""Record realtime bags across node restarts by hand, and run the bag commands on them.

    .venv/bin/python benchmarks/restart_bags.py OUT [CASE ...]   (every case by default)
    .venv/bin/python benchmarks/restart_bags.py OUT --record-only [CASE ...]
    .venv/bin/python benchmarks/restart_bags.py OUT --commands    (on OUT/*/bag)

Each case starts the README's five executables (realtime, the plant at its default
1 kHz) with the recorder on, lets the loop run, stops one node (SIGKILL, or SIGINT as
Ctrl-C in its shell) and starts it again, once or twice, while the recorder keeps
recording, then stops the graph with Ctrl-C. An observer of its own takes every encoder
sample it receives, with the plant process that was running: what each plant published,
to check the analysed timeline against. Then ``aeropend metrics BAG`` (and
``--strict``), ``plot``, ``export`` and ``reevaluate`` run on the bag, and each one's
exit code and first lines are printed with what the observer saw, as JSON, one case a
line (OUT/<case>/bag, its logs and its commands' output stay).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from aeropend_bringup.byhand import README_ORDER, ByHandGraph
from aeropend_msgs_util.cdr import joint_value
from aeropend_msgs_util.runtime.isolation import claim_domain
from aeropend_msgs_util.runtime.qos import CONTROL_QOS

#: case -> (the node stopped, how, how many times, wall seconds before each stop, after)
CASES = {
    'plant-kill-1': ('plant', 'kill', (5.0,), 4.0),
    'plant-kill-2': ('plant', 'kill', (5.0, 3.0), 4.0),
    'plant-int-1': ('plant', 'int', (5.0,), 4.0),
    'plant-int-2': ('plant', 'int', (5.0, 3.0), 4.0),
    'plant-kill-longer-last': ('plant', 'kill', (2.0,), 6.0),
    'hinf-kill-1': ('hinf', 'kill', (5.0,), 4.0),
    'motor-kill-1': ('motor', 'kill', (5.0,), 4.0),
}
AEROPEND = [str(Path(sys.executable).with_name('aeropend'))]


class EncoderLog:
    """Every /encoder sample received: (plant start it came in, stamp ns)."""

    def __init__(self, domain: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('restart_observer', context=self.context)
        self.plant_run = 0
        self.samples: list[tuple[int, int]] = []
        self.node.create_subscription(JointState, '/encoder', self._on, CONTROL_QOS, raw=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # (shut down under it)
                return

    def _on(self, data: bytes) -> None:
        self.samples.append((self.plant_run, joint_value(data, 'pivot', 'position')[0]))

    def count(self, run: int) -> int:
        return sum(1 for r, _ in self.samples if r == run)

    def summary(self) -> list[dict]:
        out = []
        for run in sorted({r for r, _ in self.samples}):
            stamps = [s for r, s in self.samples if r == run]
            out.append(
                {
                    'plant_run': run,
                    'samples': len(stamps),
                    't0': min(stamps) * 1e-9,
                    't1': max(stamps) * 1e-9,
                }
            )
        return out

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _wait(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f'timed out waiting for {what}')
        time.sleep(0.05)


def record(case: str, folder: Path, domain: int) -> dict:
    victim, how, befores, after = CASES[case]
    graph = ByHandGraph(
        folder / 'logs',
        {'hinf': {'design': 'published'}, 'recorder': {'bag_dir': str(folder / 'bag')}},
        {'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
    )
    observer = EncoderLog(domain)
    events = []
    try:
        graph.start(*README_ORDER)
        _wait(lambda: 'commanding' in graph.logs().get('hinf', ''), 90, 'the first command')
        for before in befores:
            time.sleep(before)  # the loop runs (a user watching it)
            if how == 'kill':
                graph.kill(victim)
                code = -9
            else:
                code = graph.interrupt([victim])[0][1]
            events.append({'stopped': victim, 'how': how, 'code': code})
            if victim == 'plant':
                observer.plant_run += 1
            time.sleep(1.0)  # dead a moment, as a user retyping the line
            graph.start(victim)
            if victim == 'plant':
                run = observer.plant_run
                _wait(lambda run=run: observer.count(run) > 0, 60, 'the new plant')
        time.sleep(after)
        exits = graph.interrupt(timeout=10.0)
    finally:
        observer.close()
        graph.close()
    tracebacks = [n for n, text in graph.logs().items() if 'Traceback' in text]
    return {
        'events': events,
        'exits': exits,
        'tracebacks': tracebacks,
        'observed': observer.summary(),
    }


def commands(folder: Path) -> dict:
    bag = folder / 'bag'
    runs = {
        'metrics': ['metrics', str(bag)],
        'metrics --json': ['metrics', str(bag), '--json'],
        'metrics --strict': ['metrics', str(bag), '--strict'],
        'plot': ['plot', str(bag), '--out', str(folder / 'plot.png')],
        'export': ['export', str(bag), '--csv', str(folder / 'csv')],
        'reevaluate': [
            'reevaluate',
            str(bag),
            '--controller',
            'hinf',
            '--rig',
            'breganon2021',
            '--set',
            'design=published',
            '--out',
            str(folder / 'reevaluated'),
        ],
        'metrics of the re-evaluation': ['metrics', str(folder / 'reevaluated' / 'bag')],
    }
    out = {}
    for name, args in runs.items():
        try:
            done = subprocess.run(AEROPEND + args, capture_output=True, text=True, timeout=600)
        except subprocess.TimeoutExpired:
            out[name] = {'code': 'timed out after 600 s'}
            continue
        (folder / f'{name.replace(" ", "_")}.out').write_text(done.stdout + done.stderr)
        out[name] = {
            'code': done.returncode,
            'stderr': done.stderr.strip().splitlines()[-6:],
            'stdout': done.stdout[:4000],
        }
    return out


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        print(__doc__)
        return 2
    out = Path(argv[0])
    if argv[1:] == ['--commands']:
        for folder in sorted(p.parent for p in out.glob('*/bag')):
            result = {'case': folder.name, 'load': os.getloadavg()}
            result['commands'] = commands(folder)
            print(json.dumps(result, default=str), flush=True)
        return 0
    record_only = '--record-only' in argv
    cases = [a for a in argv[1:] if a != '--record-only'] or list(CASES)
    domain = claim_domain()
    for case in cases:
        folder = out / case
        folder.mkdir(parents=True, exist_ok=True)
        result = {'case': case, 'load': os.getloadavg()}
        result.update(record(case, folder, domain))
        if not record_only:
            result['commands'] = commands(folder)
        result['load_after'] = os.getloadavg()
        (folder / 'result.json').write_text(json.dumps(result, indent=1, default=str))
        print(json.dumps(result, default=str), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
