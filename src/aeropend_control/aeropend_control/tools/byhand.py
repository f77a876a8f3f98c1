"""The by-hand graph: the installed executables as separate processes, started the way the
README's ``ros2 run`` lines start them, in any order, killed and restarted at will.

Tests and ``aeropend bench`` use it to walk the path a user walks: realtime, separate
processes, no launch file, no supervisor pairing anything by stamp. Each process gets the
caller's environment plus a domain of its own and localhost discovery; its output goes to
``<log_dir>/<name>.log`` (one file per start, numbered after the first).
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..nodes import NODES
from .scenario import executable

#: the README's by-hand graph, in its order
README_ORDER = ('plant', 'motor', 'reference', 'hinf', 'recorder')


@dataclass
class Process:
    name: str
    command: list[str]
    log: Path
    popen: subprocess.Popen
    started: float = field(default_factory=time.monotonic)


class ByHandGraph:
    """Start, kill, restart and stop the graph's executables.

    Parameters
    ----------
    log_dir : Path
        Where each process's output goes.
    params : dict
        ``{node: {name: value}}``: ``-p name:=value`` arguments per node (every node
        also gets ``use_sim_time:=true``, as the README's lines do).
    env : dict
        Extra environment (e.g. ``ROS_DOMAIN_ID``, ``FASTDDS_BUILTIN_TRANSPORTS``).
    """

    def __init__(self, log_dir: Path, params: dict[str, dict], env: dict[str, str]):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.params, self.env = params, {**os.environ, **env}
        self.procs: dict[str, Process] = {}
        self.starts: dict[str, int] = {}
        self.exits: list[tuple[str, int, float]] = []   # (name, code, seconds to stop)

    def command(self, name: str) -> list[str]:
        args = ['--ros-args', '-p', 'use_sim_time:=true']
        for key, value in self.params.get(name, {}).items():
            args += ['-p', f'{key}:={_ros_value(value)}']
        return [str(executable(*NODES[name][:2]))] + args

    def start(self, *names: str) -> None:
        for name in names:
            n = self.starts.get(name, 0)
            self.starts[name] = n + 1
            log = self.log_dir / (f'{name}.log' if n == 0 else f'{name}.{n}.log')
            command = self.command(name)
            with open(log, 'w') as f:
                popen = subprocess.Popen(command, stdout=f, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL, env=self.env)
            self.procs[name] = Process(name, command, log, popen)

    def kill(self, name: str) -> None:
        """SIGKILL: no clean-up at all, as a crash."""
        p = self.procs.pop(name)
        p.popen.kill()
        p.popen.wait()

    def alive(self, name: str) -> bool:
        return name in self.procs and self.procs[name].popen.poll() is None

    def dead(self) -> list[tuple[str, int]]:
        return [(n, p.popen.returncode) for n, p in self.procs.items()
                if p.popen.poll() is not None]

    def interrupt(self, names=None, timeout: float = 10.0) -> list[tuple[str, int, float]]:
        """SIGINT (Ctrl-C) to each, all at once, as closing every shell's process; returns
        (name, exit code, seconds it took), a code of None if it had to be killed."""
        names = list(self.procs) if names is None else list(names)
        t0 = time.monotonic()
        for name in names:
            if self.procs[name].popen.poll() is None:
                self.procs[name].popen.send_signal(signal.SIGINT)
        # each one's own stop time: watched together (waiting for one after the other
        # gave every later one the time of a slow one before it)
        ended: dict[str, tuple[int | None, float]] = {}
        while len(ended) < len(names) and time.monotonic() < t0 + timeout:
            for name in names:
                if name not in ended and self.procs[name].popen.poll() is not None:
                    ended[name] = (self.procs[name].popen.returncode, time.monotonic() - t0)
            time.sleep(0.01)
        out = []
        for name in names:
            p = self.procs.pop(name)
            if name not in ended:
                p.popen.kill()
                p.popen.wait()
                ended[name] = (None, time.monotonic() - t0)
            out.append((name, *ended[name]))
        self.exits += out
        return out

    def logs(self) -> dict[str, str]:
        """Every log written so far, by file stem (``hinf``, ``hinf.1`` after a restart)."""
        return {f.stem: f.read_text(errors='replace')
                for f in sorted(self.log_dir.glob('*.log'))}

    def close(self) -> None:
        for p in self.procs.values():
            if p.popen.poll() is None:
                p.popen.kill()
                p.popen.wait()
        self.procs.clear()
        remove_orphaned_shm()


def remove_orphaned_shm(folder: str = '/dev/shm') -> int:
    """Remove the shared-memory segments of Fast DDS participants that died without
    cleaning up (a SIGKILLed node leaves them), as ``fastdds shm clean`` does: a segment
    ``fastrtps_<id>`` is orphaned when no process holds the lock on its ``_el`` file.
    Returns how many were removed. (Its ports, ``fastrtps_port<N>``, Fast DDS itself
    takes over when it finds them dead.)"""
    removed = 0
    try:
        names = os.listdir(folder)
    except OSError:
        return 0
    for name in names:
        if not (name.startswith('fastrtps_') and name.endswith('_el')):
            continue
        lock = os.path.join(folder, name)
        try:
            fd = os.open(lock, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue   # a live participant holds it
        else:
            for path in (lock[:-3], lock):
                try:
                    os.remove(path)
                    removed += 1
                except OSError:
                    pass
        finally:
            os.close(fd)
    return removed


def _ros_value(value) -> str:
    """A parameter value as ``-p`` takes it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_ros_value(v) for v in value) + ']'
    return str(value)
