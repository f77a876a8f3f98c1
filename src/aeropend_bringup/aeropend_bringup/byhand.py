"""The by-hand graph: the installed executables as separate processes, as a user runs them.

Started the way the README's ``ros2 run`` lines start them, in any order, killed and
restarted at will.

Tests and ``aeropend bench`` use it to walk the path a user walks: realtime, separate
processes, no launch file, no supervisor pairing anything by stamp. Each process gets the
caller's environment plus a domain of its own and localhost discovery; its output goes to
``<log_dir>/<name>.log`` (one file per start, numbered after the first). A node can be run
from another program (``programs``: a test's deliberately wrong controller), with the
same name and parameters.

A realtime run on a busy machine measures the machine as much as the loop:
:class:`HeadroomMonitor` reads the run's own headroom from every node's ``/diagnostics``
(the plant's loop figures, skips and sim time; what the controller dropped as late; what
the recorder lost), so a check can tell "the machine could not hold the rate"
(:meth:`RunHeadroom.skip_reason`) from "the loop is wrong".
"""

from __future__ import annotations

import fcntl
import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from aeropend_control.nodes import NODES
from aeropend_msgs_util.loopstats import LoopHeadroom
from aeropend_msgs_util.runtime.inputs import LAG_BOUNDS_MS

from .scenario import executable

#: the README's by-hand graph, in its order
README_ORDER = ('plant', 'motor', 'reference', 'hinf', 'recorder')


@dataclass
class Process:
    """A started executable: its name, command line, log file and process."""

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
    programs : dict, optional
        ``{node: argv}``: start that node with this command line (then its ``--ros-args``)
        in place of its installed executable, e.g. ``[sys.executable, 'wrong_hinf.py']``
        for a test's deliberately wrong controller: nothing a user can switch on.
    """

    def __init__(
        self,
        log_dir: Path,
        params: dict[str, dict],
        env: dict[str, str],
        programs: dict[str, list[str]] | None = None,
    ):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.params, self.env = params, {**os.environ, **env}
        self.programs = dict(programs or {})
        self.procs: dict[str, Process] = {}
        self.starts: dict[str, int] = {}
        self.exits: list[tuple[str, int, float]] = []  # (name, code, seconds to stop)

    def command(self, name: str) -> list[str]:
        """Return the command line that starts node ``name`` (installed, or ``programs``)."""
        args = ['--ros-args', '-p', 'use_sim_time:=true']
        for key, value in self.params.get(name, {}).items():
            args += ['-p', f'{key}:={_ros_value(value)}']
        program = self.programs.get(name) or [str(executable(*NODES[name][:2]))]
        return list(program) + args

    def start(self, *names: str) -> None:
        """Start each node, its output to a new ``<log_dir>/<name>[.<n>].log``."""
        for name in names:
            n = self.starts.get(name, 0)
            self.starts[name] = n + 1
            log = self.log_dir / (f'{name}.log' if n == 0 else f'{name}.{n}.log')
            command = self.command(name)
            with open(log, 'w') as f:
                popen = subprocess.Popen(
                    command,
                    stdout=f,
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                    env=self.env,
                )
            self.procs[name] = Process(name, command, log, popen)

    def kill(self, name: str) -> None:
        """Send SIGKILL: no clean-up at all, as a crash."""
        p = self.procs.pop(name)
        p.popen.kill()
        p.popen.wait()

    def alive(self, name: str) -> bool:
        """Tell whether node ``name`` was started and has not exited."""
        return name in self.procs and self.procs[name].popen.poll() is None

    def dead(self) -> list[tuple[str, int]]:
        """Return the started nodes that have exited, with their exit codes."""
        return [
            (n, p.popen.returncode) for n, p in self.procs.items() if p.popen.poll() is not None
        ]

    def interrupt(
        self, names=None, timeout: float = 10.0, on_timeout=None
    ) -> list[tuple[str, int, float]]:
        """Send SIGINT (Ctrl-C) to each, all at once, as closing every shell's process.

        ``on_timeout(name, pid)`` is called for each one still running after ``timeout``
        seconds, before it is killed (e.g. to read its stacks).

        Returns
        -------
        list of tuple
            (name, exit code, seconds it took) per node; a code of None if it had to be
            killed after ``timeout`` seconds.
        """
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
                if on_timeout is not None and p.popen.poll() is None:
                    on_timeout(name, p.popen.pid)
                p.popen.kill()
                p.popen.wait()
                ended[name] = (None, time.monotonic() - t0)
            out.append((name, *ended[name]))
        self.exits += out
        return out

    def logs(self) -> dict[str, str]:
        """Return every log written so far, by file stem (``hinf``, ``hinf.1`` after a restart)."""
        return {f.stem: f.read_text(errors='replace') for f in sorted(self.log_dir.glob('*.log'))}

    def close(self) -> None:
        """Kill what still runs and remove the Fast DDS segments the dead left."""
        for p in self.procs.values():
            if p.popen.poll() is None:
                p.popen.kill()
                p.popen.wait()
        self.procs.clear()
        remove_orphaned_shm()


#: Bounds of a by-hand run's headroom (:meth:`RunHeadroom.shortfall`) besides the loop's
#: own (``loopstats.LoopHeadroom``: no sim time skipped, the median torque within 5
#: periods, 99 % within 0.1 s). Each is where a check of the loop stops being one: sim
#: time keeping under 0.9 of wall time, or over 5 % of the encoder samples dropped by a
#: controller as late (the checks ask for 95 % answered). (What the recorder lost is
#: shown, not judged: a slow recorder does not make the loop wrong or right.)
MIN_SIM_PER_WALL = 0.9
MAX_DROPPED_LATE = 0.05
#: A node held up over this [ms] (a sample it took that long after its publication, or
#: the plant catching up that far): what the rod cannot stand (``loopstats.MAX_ANSWER_S``).
MAX_STALL_MS = 500
#: How far from its target a stall can leave the rod, by the bound it was over [ms] ->
#: [rad]: the worst |theta - pi| 9 s after the pi step for a stall as long as the
#: bound's next one (100, 200, 500 ms) starting at any moment of the first 8 s (every
#: 50 ms, then 10 ms around the worst), in the ROS-free loop at 250 Hz (the controller
#: stalled, the motor holding its last command for its 50 ms watchdog, then off):
#: 0.096, 0.288 and 0.923 rad, all in the swing-up, 0.65-0.7 s after the step
#: (tests/test_headroom.py recomputes them), with a margin for the moments in between.
#: Held up less than the watchdog, the loop only sees a delay: 60 ms leaves it within
#: 0.03 rad wherever it falls. A miss beyond these is the loop's, whatever the machine did.
STALL_MISS_RAD = {50: 0.12, 100: 0.35, 200: 1.0}


#: A run queue over this many runnable processes per core (the 1-minute load average):
#: each gets under half a core. What a check can say when a by-hand graph did not even
#: start (no plant report to read): five processes import 100-200 MB of Python each,
#: seconds of CPU apiece, and at a load of 17 on two cores they were still importing
#: after a minute.
MAX_RUN_QUEUE_PER_CORE = 2.0


def run_queue_per_core() -> float:
    """Return the machine's 1-minute load average per core.

    Its headroom where the graph's own figures are not there yet (the graph still starting).
    """
    return os.getloadavg()[0] / (os.cpu_count() or 1)


@dataclass(frozen=True)
class RunHeadroom:
    """A stretch of a by-hand run, as its nodes measured it (:meth:`HeadroomMonitor.between`).

    ``loop``: the plant's figures (samples, periods late, sensor-to-actuator p50, p99
    and slowest, late ticks, sim time skipped); ``wall_s``: wall time between the
    plant's two reports, as received (NaN for a stretch from the run's start: not
    judged); ``dropped_late``: encoder samples a controller dropped as late (the
    machine stalled it, and newer ones were waiting; of the controllers, the one that
    dropped most); ``recorder_lost``: encoder samples that never reached the recorder;
    ``watchdog_trips``: the motor's (shown, not judged: a dead controller trips it too);
    ``stalled_ms``: the largest of
    ``inputs.LAG_BOUNDS_MS`` some node was held up over (a sample it took that long after
    it was published, or the plant catching up that far; 0: none over 50 ms), and
    ``held_up`` how often over 50 ms: a controller held up is what the plant cannot see,
    the motor's watchdog answers for it.
    """

    loop: LoopHeadroom
    wall_s: float
    dropped_late: int
    recorder_lost: int
    watchdog_trips: int
    stalled_ms: int = 0  # the largest bound of LAG_BOUNDS_MS a node was held up over
    held_up: int = 0  # samples taken over 50 ms late, and plant catch-ups as long

    @property
    def sim_per_wall(self) -> float:
        """Sim time over wall time in the stretch (NaN for an empty stretch)."""
        return self.loop.sim_s / self.wall_s if self.wall_s > 0 else math.nan

    def shortfall(self) -> list[str]:
        """Return why the machine did not hold the rate over this stretch.

        The loop's own reasons, then sim time and late drops beyond this module's bounds;
        empty where it held (then a check's verdict stands).
        """
        out = self.loop.shortfall()
        if self.sim_per_wall < MIN_SIM_PER_WALL:
            out.append(
                f'sim time kept {self.sim_per_wall:.3f} of wall time (bound {MIN_SIM_PER_WALL:g})'
            )
        samples = max(self.loop.samples, 1)
        if self.dropped_late / samples > MAX_DROPPED_LATE:
            out.append(
                f'the controller dropped {self.dropped_late / samples:.1%} of the '
                f'encoder samples as late (bound {MAX_DROPPED_LATE:.0%})'
            )
        if self.stalled_ms >= MAX_STALL_MS:
            out.append(f'a node was held up over {self.stalled_ms} ms (bound {MAX_STALL_MS} ms)')
        return out

    def miss_reason(self, error: float, band: float) -> str | None:
        """Return why the machine may have made the rod miss its target, or None.

        Where the rod missed its target by ``error`` [rad] (more than ``band``): why the
        machine may have done it (a node held up longer than the motor's watchdog in
        the stretch, and a stall that long can leave the rod that far off:
        ``STALL_MISS_RAD``), for ``pytest.skip``; None where the miss is the loop's.
        """
        allowed = STALL_MISS_RAD.get(self.stalled_ms, 0.0)
        if error <= band or error >= allowed:
            return None
        return (
            f'the rod ends {error:.3f} rad from its target (band {band:g}), and the '
            f'machine held a node up over {self.stalled_ms} ms ({self.held_up} samples '
            f'taken over 50 ms late): a stall that long can leave it up to '
            f"{allowed:g} rad off, so this miss is not the loop's to judge "
            f'({self.describe()})'
        )

    def describe(self) -> str:
        """Return every figure, in one line."""
        held = (
            f'held up over {self.stalled_ms} ms ({self.held_up} samples taken over 50 ms late)'
            if self.stalled_ms
            else 'no node held up over 50 ms'
        )
        return (
            f'{self.loop.describe()}; sim/wall {self.sim_per_wall:.3f}; {held}; '
            f'{self.dropped_late} encoder samples dropped as late, '
            f'{self.recorder_lost} lost by the recorder; '
            f'{self.watchdog_trips} watchdog trips'
        )

    def skip_reason(self) -> str | None:
        """Return why the machine did not hold the rate, with the figures; None if it did.

        What a test passes to ``pytest.skip``, so that the report shows it.
        """
        reasons = self.shortfall()
        if not reasons:
            return None
        return (
            f'the machine could not hold {self.loop.rate_hz:g} Hz: '
            f'{"; ".join(reasons)} ({self.describe()})'
        )


class HeadroomMonitor:
    """Every node's status on ``/diagnostics`` over a by-hand run, for its headroom.

    Subscribes on ``node``, an rclpy node of the caller's that the caller spins (a
    test's observer). Each node reports once a second: :meth:`mark` where a stretch to
    judge begins and where it ends (wall times), then :meth:`between` gives its
    :class:`RunHeadroom` from the reports received in between. Counters of a node
    restarted in the stretch (a kill test) are summed over both processes.

    Example (a test, with ``observer`` spinning its node)::

        headroom = HeadroomMonitor(observer.node)
        ...                                   # start the graph, reach the step
        start = headroom.mark()
        ...                                   # run the stretch the check judges
        why = headroom.between(start, headroom.mark()).skip_reason()
        if why:
            pytest.skip(why)                  # the machine, not the loop
        ...                                   # the check's verdict stands
    """

    def __init__(self, node, topic: str = '/diagnostics', clock=time.monotonic) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from aeropend_msgs_util.runtime.qos import CONTROL_QOS

        self.clock = clock  # (monotonic seconds; a test's own)
        self.reports: dict[str, list[tuple[float, dict]]] = {}  # name -> [(wall, values)]
        self.sub = node.create_subscription(DiagnosticArray, topic, self._on, CONTROL_QOS)

    def _on(self, msg) -> None:
        now = self.clock()
        for status in msg.status:
            self.reports.setdefault(status.name, []).append(
                (now, {kv.key: kv.value for kv in status.values})
            )

    def mark(self) -> float:
        """Return the wall time (monotonic) a stretch begins or ends at."""
        return self.clock()

    def plant(self) -> str | None:
        """Return the name of the node that reports the loop (the plant), once it has."""
        for name, reports in self.reports.items():
            if any('loop published' in values for _, values in reports):
                return name
        return None

    def between(self, start: float, end: float) -> RunHeadroom:
        """Return the stretch between two marks, as the nodes measured it.

        From the newest report at or before ``start`` (from the run's start if none) to the
        newest at or before ``end``.

        Raises
        ------
        RuntimeError
            If no plant has reported its loop on ``/diagnostics``, or it reported
            nothing before the stretch ended.
        """
        plant = self.plant()
        if plant is None:
            raise RuntimeError('no plant has reported its loop on /diagnostics')
        before = [r for r in self.reports[plant] if r[0] <= start]
        after = [r for r in self.reports[plant] if r[0] <= end]
        if not after:
            raise RuntimeError(f'{plant} reported nothing before the stretch ended')
        (w0, v0), (w1, v1) = (before[-1] if before else (math.nan, None)), after[-1]
        loop = LoopHeadroom.between(v0, v1)
        wall = w1 - w0 if v0 is not None else math.nan
        held = {
            ms: self._increase(
                lambda k, ms=ms: (
                    k.endswith(f'arrived over {ms} ms late') or k == f'caught up over {ms} ms'
                ),
                start,
                end,
            )
            for ms in LAG_BOUNDS_MS
        }
        return RunHeadroom(
            loop=loop,
            wall_s=wall,
            # (each controller answers every sample: two beside a selector are not twice late)
            dropped_late=self._increase(
                lambda k: k.endswith(' dropped (late)'), start, end, most=True
            ),
            recorder_lost=self._increase(lambda k: k.endswith('encoder lost'), start, end),
            watchdog_trips=self._increase(lambda k: k == 'watchdog trips', start, end),
            stalled_ms=max([ms for ms, n in held.items() if n > 0], default=0),
            held_up=held[LAG_BOUNDS_MS[0]],
        )

    def _increase(self, keys, start: float, end: float, most: bool = False) -> int:
        """Return how much the counters named by ``keys`` grew from ``start`` to ``end``.

        Over every node (``most``: in the node where they grew most); a node restarted in
        between (its running counts went back) counts from zero again. (A reason's
        counter appears once it is not zero.)
        """
        grew = []
        for reports in self.reports.values():
            total, previous = 0, {}
            for wall, values in reports:
                if wall > end:
                    break
                if wall > start:
                    restarted = _restarted(previous, values)
                    for key, value in values.items():
                        if keys(key):
                            last = 0 if restarted else int(float(previous.get(key, 0)))
                            total += int(float(value)) - last
                previous = values
            grew.append(total)
        return max(grew, default=0) if most else sum(grew)


#: counts that only grow while a process lives: one that went back is a new process
_RUNNING_COUNTS = ('answered', 'commands', 'messages', 'loop published')


def _restarted(previous: dict, values: dict) -> bool:
    for key, value in previous.items():
        if (key in _RUNNING_COUNTS or key.endswith(' admitted')) and key in values:
            try:
                if float(values[key]) < float(value):
                    return True
            except ValueError:
                pass
    return False


def remove_orphaned_shm(folder: str = '/dev/shm') -> int:
    """Remove the shared-memory segments of Fast DDS participants that died uncleanly.

    A SIGKILLed node leaves them; as ``fastdds shm clean`` does, a segment
    ``fastrtps_<id>`` is orphaned when no process holds the lock on its ``_el`` file.
    Returns how many were removed. (Its ports, ``fastrtps_port<N>``, Fast DDS itself
    takes over when it finds them dead.)
    """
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
            continue  # a live participant holds it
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
    """Return a parameter value as ``-p`` takes it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_ros_value(v) for v in value) + ']'
    return str(value)
