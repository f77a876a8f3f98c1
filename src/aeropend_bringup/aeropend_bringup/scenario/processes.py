"""A scenario's graph as separate processes: found, started, watched and stopped.

The installed executables are found as ``ros2 run`` finds them, started with the run's
parameter file, watched, and stopped with SIGINT (so that the recorder finalizes its bag).

Each process writes its output to ``<out_dir>/logs/<name>.log``; a node that exits early
is reported with the tail of that log.
"""

from __future__ import annotations

import importlib
import os
import shlex
import signal
import subprocess
from pathlib import Path

from aeropend_control.nodes import NODES

from .model import Scenario, ScenarioError, write_params_file


def executable(package: str, name: str) -> Path:
    """Find an installed executable, ``<prefix>/lib/<package>/<name>``, as ``ros2 run`` does.

    Parameters
    ----------
    package : str
        The ROS package (its Python package has the same name).
    name : str
        The executable.

    Returns
    -------
    Path
        The first executable file among the package's own install prefix and every
        ``AMENT_PREFIX_PATH`` entry.

    Raises
    ------
    ScenarioError
        None of them has it (the workspace is not built).
    """
    module = importlib.import_module(package)
    # <prefix>/lib/python3.X/site-packages/<package>/__init__.py -> <prefix>
    prefix = Path(module.__file__).resolve().parents[4]
    candidates = [prefix / 'lib' / package / name]
    for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if entry:
            candidates.append(Path(entry) / 'lib' / package / name)
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    raise ScenarioError(
        f'executable {package}/{name} not found (looked in '
        f'{[str(c) for c in candidates]}); build the workspace: make setup'
    )


def start_processes(
    scenario: Scenario,
    mode: str,
    bag_dir: Path,
    out_dir: Path,
    procs: dict[str, subprocess.Popen],
    remote: tuple[str, ...] = (),
) -> dict[str, subprocess.Popen]:
    """Start the graph's executables, all but the ``remote`` ones.

    Every command is resolved before anything starts; :func:`remote_commands` says how
    to start the ``remote`` nodes elsewhere.

    Parameters
    ----------
    scenario : Scenario
    mode : str
        One of :data:`~.model.MODES`.
    bag_dir : Path
        The recorder's bag folder.
    out_dir : Path
        The run's folder: ``params.yaml`` and ``logs/`` are written into it.
    procs : dict
        Filled with ``{node: process}`` as each starts: the caller's, so that a failure
        part-way still leaves every started process to :func:`stop_processes`.
    remote : tuple of str
        Nodes of the graph started elsewhere.

    Returns
    -------
    dict
        ``procs``.
    """
    params_file = out_dir / 'params.yaml'
    write_params_file(scenario, mode, bag_dir, params_file)
    logs = out_dir / 'logs'
    logs.mkdir(exist_ok=True)
    names = [n for n in ['recorder'] + scenario.graph if n not in remote]
    commands = {
        name: _command(scenario, name, params_file) for name in names
    }  # all resolved before anything starts
    for name in names:
        with open(logs / f'{name}.log', 'w') as log:
            procs[name] = subprocess.Popen(
                commands[name], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
            )
    return procs


def _command(scenario: Scenario, name: str, params_file: Path) -> list[str]:
    return [
        str(executable(*NODES[name][:2])),
        '--ros-args',
        '-r',
        f'__ns:={scenario.namespace}',
        *scenario.remaps(),
        '--params-file',
        str(params_file.resolve()),
    ]


def remote_commands(scenario: Scenario, out_dir: Path, remote: tuple[str, ...]) -> list[str]:
    """Return the command lines that start the ``remote`` nodes of a run in ``out_dir``.

    Parameters
    ----------
    scenario : Scenario
    out_dir : Path
        The run's folder (its ``params.yaml``).
    remote : tuple of str
        Nodes of the graph started elsewhere.

    Returns
    -------
    list of str
        One shell command line per node: this machine's executables (``ros2 run
        <package> <name>`` on a full install), with the run's parameter file.
    """
    return [shlex.join(_command(scenario, name, Path(out_dir) / 'params.yaml')) for name in remote]


def log_tail(out_dir: Path, name: str, lines: int = 5) -> str:
    """Return the last ``lines`` lines of a node's log, joined by ``|`` ('' if none)."""
    try:
        return ' | '.join((out_dir / 'logs' / f'{name}.log').read_text().splitlines()[-lines:])
    except OSError:
        return ''


def exited(procs: dict[str, subprocess.Popen], out_dir: Path, plant_done: bool) -> str | None:
    """Say what is wrong if a node of the graph has exited, or return None.

    Parameters
    ----------
    procs : dict
        ``{node: process}`` of :func:`start_processes`.
    out_dir : Path
        The run's folder (its logs).
    plant_done : bool
        The run reached its duration: the plant exits by itself then (exit code 0).

    Returns
    -------
    str or None
        ``node NAME exited with code N: <log tail>`` for the first node that exited.
    """
    dead = [
        n
        for n, p in procs.items()
        if p.poll() is not None and not (n == 'plant' and p.returncode == 0 and plant_done)
    ]
    if not dead:
        return None
    return (
        f'node {dead[0]} exited with code {procs[dead[0]].returncode}: '
        f'{log_tail(out_dir, dead[0])}'
    )


def stop_processes(procs: dict[str, subprocess.Popen], out_dir: Path) -> None:
    """SIGINT the graph, the recorder last so that it has everything when it finalizes.

    A process that has not exited 10 s after its SIGINT is killed.

    Parameters
    ----------
    procs : dict
        ``{node: process}`` of :func:`start_processes`.
    out_dir : Path
        The run's folder.
    """
    order = [n for n in procs if n != 'recorder'] + (['recorder'] if 'recorder' in procs else [])
    for name in order:
        p = procs[name]
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
