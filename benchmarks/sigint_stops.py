"""Stop the by-hand graph with Ctrl-C (SIGINT to every process at once) many times over,
and count what went wrong: exit codes other than 0, stops slower than 2 s, tracebacks.

    .venv/bin/python benchmarks/sigint_stops.py [N] [KEEP]   (200 rounds by default)

Each round starts the README's five executables (realtime, 1 kHz), waits until the
controller commands, lets the loop run a moment, and interrupts them all. Prints one line
per problem and a JSON summary at the end. The logs of a round with a problem are kept in
``KEEP/round<i>/`` (default ``$TMPDIR/sigint_stops-logs``), with the native stacks (gdb, if
installed) of a node that had not stopped after 10 s, read before it is killed.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from aeropend_bringup.byhand import README_ORDER, ByHandGraph
from aeropend_msgs_util.runtime.isolation import claim_domain


def native_stacks(log_dir: Path):
    """Return ``on_timeout`` for ByHandGraph.interrupt: gdb's stacks of a stuck node."""

    def dump(name: str, pid: int) -> None:
        if shutil.which('gdb') is None:
            return
        with open(log_dir / f'{name}.stuck.gdb', 'w') as out:
            subprocess.run(
                ['gdb', '-p', str(pid), '-batch', '-ex', 'thread apply all bt'],
                stdout=out,
                stderr=subprocess.STDOUT,
                timeout=120,
            )

    return dump


def one_round(folder: Path, domain: int) -> list[str]:
    graph = ByHandGraph(
        folder / 'logs',
        {'hinf': {'design': 'published'}, 'recorder': {'bag_dir': str(folder / 'bag')}},
        {'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
    )
    problems = []
    try:
        graph.start(*README_ORDER)
        deadline = time.monotonic() + 60
        while 'commanding' not in graph.logs().get('hinf', ''):
            if time.monotonic() > deadline or graph.dead():
                problems.append(f'no command within 60 s (dead: {graph.dead()})')
                break
            time.sleep(0.1)
        time.sleep(0.3)  # the loop runs a moment (what is interrupted is the point)
        for name, code, seconds in graph.interrupt(
            timeout=10.0, on_timeout=native_stacks(folder / 'logs')
        ):
            if code != 0:
                problems.append(f'{name} exited with {code}')
            elif seconds > 2.0:
                problems.append(f'{name} took {seconds:.1f} s to stop')
        for name, text in graph.logs().items():
            if 'Traceback' in text:
                problems.append(
                    f'{name} printed a traceback: {text[text.index("Traceback") :][:300]}'
                )
            for line in text.splitlines():
                if 'tearing down took' in line:  # the last resort of spin.run_nodes
                    problems.append(f'{name}: {line}')
            if 'most recent call first' in text:  # faulthandler's dump of a hung teardown
                problems.append(
                    f'{name} hung in teardown:\n{text[text.index("Thread 0x") :][:3000]}'
                )
    finally:
        graph.close()
    return problems


def main(argv=None) -> int:
    args = argv or sys.argv[1:]
    rounds = int(args[0]) if args else 200
    keep = Path(args[1]) if len(args) > 1 else Path(tempfile.gettempdir()) / 'sigint_stops-logs'
    domain = claim_domain()
    failed = []
    t0 = time.monotonic()
    for i in range(rounds):
        with tempfile.TemporaryDirectory() as tmp:
            problems = one_round(Path(tmp), domain)
            if problems:
                shutil.copytree(Path(tmp) / 'logs', keep / f'round{i}', dirs_exist_ok=True)
        for p in problems:
            print(f'round {i}: {p}', flush=True)
        if problems:
            failed.append(i)
    print(
        json.dumps(
            {
                'rounds': rounds,
                'rounds_with_problems': len(failed),
                'failed_rounds': failed,
                'logs_of_failed_rounds': str(keep) if failed else None,
                'wall_s': round(time.monotonic() - t0, 1),
            }
        )
    )
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
