"""aeropend bench: the loop's speed against a bare-rclpy chain measured in the same minute,
and the other figures the README shows. Prints figures, asserts nothing (speed targets
live here, not in the tests), and ends with one JSON line.

    aeropend bench [--quick] [--json] [--duration S]     (make bench)

- ``lockstep_steps_per_s``: the project's loop (``breganon-pi-step``, recorded; from its
  first step to its last: start-up and analysis excluded) in one process and as separate
  processes, and ``bare_steps_per_s`` for the chain of ``bare_chain.py``; ``ratio``.
- ``realtime``: the by-hand graph (plant at 1 kHz realtime, motor, reference, hinf,
  recorder) for ``--duration`` seconds (60; 10 with ``--quick``) after a warm-up of
  ``WARM_UP_S``, as separate processes (the executables) and as one process (``graph``),
  and the bare chain alike: ``late_fraction``, sensor-to-actuator latency ``p50_us``,
  ``p99_us``, ``max_us`` (from the plant's ``diagnostics``: ``aeropend_msgs_util.loopstats``),
  CPU % and RSS growth (MB/min) per process.
- ``first_output_s``: each node's time to first output (process start to its first
  message on its output topic), quiet and loaded (``first_output.py``).
- ``lmi_design_s``, ``hinf_synthesis_s``, ``bag_read_msgs_per_s`` (``load_series`` on a
  60 s, 1 kHz bag), and the per-sample cost of the ROS-free pieces.
- ``batch``: the sweep's closed loop on one core, one case at a time and as a batch
  (``aeropend_control.simulation.batch``): plant steps per second and their ratio.

Speeds on a shared machine vary by tens of percent from minute to minute: every ratio is
taken against the bare chain run right before, in the same conditions.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import signal
import struct
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

HERE = Path(__file__).resolve().parent
WARM_UP_S = 2.0


# -- processes --------------------------------------------------------------------------


def _cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _rss_mb(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    return math.nan


def _env(domain: int) -> dict:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


def _bare(mode: str, layout: str, amount: float, domain: int) -> dict:
    out = subprocess.run(
        [sys.executable, str(HERE / 'bare_chain.py'), mode, layout, str(amount)],
        env=_env(domain),
        capture_output=True,
        text=True,
        timeout=amount * 10 + 120,
    )
    if out.returncode != 0:
        raise RuntimeError(f'bare chain {mode} {layout} failed: {out.stderr[-500:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


# -- lockstep ---------------------------------------------------------------------------


def lockstep(steps: int, domain: int) -> dict:
    from aeropend_bringup.scenario import load_scenario, run

    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    # (without viz: the bare chain has the loop's topology, and viz is no part of the loop)
    sc = dataclasses.replace(load_scenario('breganon-pi-step'), duration=steps / 1000.0, viz=False)
    ours, bare = {}, {}
    for layout, in_process in (('one_process', True), ('separate_processes', False)):
        bare[layout] = _bare('lockstep', 'one' if in_process else 'procs', steps, domain)[
            'steps_per_s'
        ]
        timing: dict = {}
        with tempfile.TemporaryDirectory() as tmp:
            run(sc, Path(tmp), in_process=in_process, log=lambda *_: None, timing=timing)
        ours[layout] = round(timing['steps'] / timing['wall_s'], 1)
        print(
            f'lockstep, {layout.replace("_", " "):18s}: {ours[layout]:7.0f} steps/s, bare '
            f'chain {bare[layout]:7.0f}: ratio {ours[layout] / bare[layout]:.2f}'
        )
    return {
        'lockstep_steps_per_s': ours,
        'bare_steps_per_s': bare,
        'ratio': {k: round(ours[k] / bare[k], 3) for k in ours},
    }


# -- realtime ---------------------------------------------------------------------------


class _Diagnostics:
    """The plant's newest loop snapshot, read from ``/diagnostics``."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        from aeropend_msgs_util.runtime.qos import CONTROL_QOS

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('bench_observer', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.loop: dict | None = None
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on, CONTROL_QOS)

    def _on(self, msg) -> None:
        for status in msg.status:
            if status.name == '/plant':
                values = {kv.key: kv.value for kv in status.values}
                if 'loop published' in values:
                    self.loop = {
                        k[len('loop ') :]: v for k, v in values.items() if k.startswith('loop ')
                    }

    def spin(self, seconds: float, until=lambda: False) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def realtime_ours(layout: str, seconds: float, domain: int) -> dict:
    """The by-hand graph at 1 kHz, as separate processes or in one (``graph``)."""
    from aeropend_bringup.byhand import README_ORDER, ByHandGraph
    from aeropend_bringup.scenario import executable
    from aeropend_msgs_util.loopstats import LoopStats

    diagnostics = _Diagnostics(domain)
    with tempfile.TemporaryDirectory() as tmp:
        bag = str(Path(tmp) / 'bag')
        if layout == 'separate_processes':
            graph = ByHandGraph(
                Path(tmp) / 'logs',
                {'hinf': {'design': 'published'}, 'recorder': {'bag_dir': bag}},
                {'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
            )
            graph.start(*README_ORDER)
            pids = {n: p.popen.pid for n, p in graph.procs.items()}
        else:
            proc = subprocess.Popen(
                [
                    str(executable('aeropend_control', 'graph')),
                    '--ros-args',
                    '-p',
                    'use_sim_time:=true',
                    '-p',
                    f'bag_dir:={bag}',
                    '-p',
                    'design:=published',
                ],
                env=_env(domain),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            pids = {'graph': proc.pid}
        try:
            diagnostics.spin(
                60.0,
                until=lambda: (
                    diagnostics.loop is not None and int(diagnostics.loop['published']) > 0
                ),
            )
            if diagnostics.loop is None:
                raise RuntimeError(f'realtime {layout}: the plant never reported its loop')
            diagnostics.spin(WARM_UP_S)
            first, t0 = dict(diagnostics.loop), time.monotonic()
            cpu0 = {n: _cpu_s(p) for n, p in pids.items()}
            rss0 = {n: _rss_mb(p) for n, p in pids.items()}
            diagnostics.spin(seconds)
            wall = time.monotonic() - t0
            cpu = {n: round(100 * (_cpu_s(p) - cpu0[n]) / wall, 1) for n, p in pids.items()}
            rss = {n: round(_rss_mb(p), 1) for n, p in pids.items()}
            growth = {n: round((rss[n] - rss0[n]) / (wall / 60), 2) for n in pids}
            last = dict(diagnostics.loop)
        finally:
            if layout == 'separate_processes':
                graph.interrupt()
            else:
                proc.send_signal(signal.SIGINT)
                proc.wait(timeout=20)
            diagnostics.close()
    out = LoopStats.figures(last, first)
    out.update(cpu_percent=cpu, rss_mb=rss, rss_growth_mb_per_min=growth)
    return out


def realtime(seconds: float, domain: int) -> dict:
    out = {}
    for layout, bare_layout in (('one_process', 'one'), ('separate_processes', 'procs')):
        bare = _bare('realtime', bare_layout, seconds, domain)
        ours = realtime_ours(layout, seconds, domain)
        out[layout] = {
            **ours,
            'bare': {k: bare.get(k) for k in ('late_fraction', 'p50_us', 'p99_us', 'max_us')},
        }
        print(
            f'realtime 1 kHz, {layout.replace("_", " "):18s}: late {ours["late_fraction"]:.1%} '
            f'(bare {bare["late_fraction"]:.1%}), sensor to actuator p50 '
            f'{ours.get("p50_us", math.nan):.0f} / p99 {ours.get("p99_us", math.nan):.0f} / max '
            f'{ours["max_us"]:.0f} us (bare {bare.get("p50_us", math.nan):.0f} / '
            f'{bare.get("p99_us", math.nan):.0f} / {bare["max_us"]:.0f}); CPU % '
            f'{ours["cpu_percent"]}; RSS MB/min {ours["rss_growth_mb_per_min"]}'
        )
    return out


# -- start-up ---------------------------------------------------------------------------


def first_output(domain: int, repeats: int) -> dict:
    """Each node's time to first output, quiet and loaded (``first_output.py``)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        'aeropend_first_output', HERE / 'first_output.py'
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.measure(domain, repeats)


# -- design, bags, kernels --------------------------------------------------------------


def hinf_synthesis_s() -> float:
    from aeropend_control import hinf
    from aeropend_plant.rig import load_rig

    rig = load_rig('breganon2021')
    runs = sorted(timeit.repeat(lambda: hinf.design('central', rig.J, rig.b), number=1, repeat=5))
    print(f'H-infinity synthesis (central): {runs[2] * 1e3:6.1f} ms (median of 5)')
    return runs[2]


def lmi_design_s() -> float:
    from aeropend_control import switched
    from aeropend_plant.rig import load_rig

    rig = load_rig('yamanaka2024')
    runs = sorted(timeit.repeat(lambda: switched.design_for_rig(rig), number=1, repeat=5))
    print(
        f'LMI design (yamanaka2024), cvxpy set-up included: {runs[2] * 1e3:6.1f} ms (median of 5)'
    )
    return runs[2]


def write_synthetic_bag(bag_dir: Path, seconds: float = 60.0, rate_hz: int = 1000) -> int:
    """A bag shaped like a recorded H-infinity/switched run: /clock and six graph topics
    (five JointState, one Int32) at ``rate_hz``, CDR from aeropend_msgs_util.cdr's
    encoders (mcap_ros2's bytes, which rosbags reads too). Returns the message count."""
    from aeropend_msgs_util import cdr
    from aeropend_msgs_util.bag import BagWriter

    js, ns = 'sensor_msgs/msg/JointState', '/bench'
    with BagWriter(bag_dir) as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for topic in (
            'encoder',
            'reference',
            'torque_command',
            'applied_torque',
            'motor_voltages',
        ):
            bag.add_topic(f'{ns}/{topic}', js)
        bag.add_topic(f'{ns}/switching_index', 'std_msgs/msg/Int32')
        for k in range(int(seconds * rate_hz)):
            t_ns = k * (1_000_000_000 // rate_hz)
            sec, nanosec = divmod(t_ns, 1_000_000_000)
            y, u = math.sin(k * 1e-3), 0.1 * math.cos(k * 1e-3)
            bag.write('/clock', b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nanosec), t_ns)
            for topic, kw in (
                ('encoder', {'position': [y]}),
                ('reference', {'position': [1.0]}),
                ('torque_command', {'effort': [u]}),
                ('applied_torque', {'effort': [u]}),
                ('motor_voltages', {'effort': [max(u, 0) * 20, 0.0]}),
            ):
                names = ['left_motor', 'right_motor'] if topic == 'motor_voltages' else ['pivot']
                bag.write(
                    f'{ns}/{topic}', cdr.encode_joint_state(sec, nanosec, name=names, **kw), t_ns
                )
            bag.write(f'{ns}/switching_index', cdr.encode_int32(1 + k % 8), t_ns)
        return bag.message_count


def bag_read_msgs_per_s(seconds: float = 60.0) -> float:
    """Messages per second that ``analysis.load_series`` reads from a 60 s, 1 kHz bag."""
    from aeropend_bringup.bagtools.analysis import load_series

    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bag'
        count = write_synthetic_bag(bag, seconds)
        size = (bag / 'bag_0.mcap').stat().st_size
        runs = []
        for _ in range(3):
            t0 = time.perf_counter()
            load_series(bag)
            runs.append(time.perf_counter() - t0)
        wall = sorted(runs)[1]
    print(
        f'bag read: {count / wall:9.0f} messages/s ({count} messages, {size / 1e6:.0f} MB, '
        f'{seconds:g} s at 1 kHz, load_series in {wall:.2f} s, median of 3)'
    )
    return count / wall


def kernels_us() -> dict:
    from aeropend_control import hinf
    from aeropend_plant.model import Pendulum
    from aeropend_plant.motor import MotorAllocator
    from aeropend_plant.rig import load_rig

    rig = load_rig('breganon2021')
    p = Pendulum(rig, 0.1, 0.0, 10)
    m = MotorAllocator('differential', left_fit=rig.left_fit, right_fit=rig.right_fit)
    c = hinf.DiscreteController(*hinf.discretize(hinf.published_design(), 1e-3))
    n, out = 2000, {}
    for key, fn in (
        ('plant_sample', lambda: p.advance(0.1, 1e-3)),
        ('motor_allocation', lambda: m.allocate(0.3)),
        ('motor_allocation_saturated', lambda: m.allocate(5.0)),
        ('hinf_step', lambda: c.step(0.01)),
    ):
        out[key] = round(timeit.timeit(fn, number=n) / n * 1e6, 2)
    print(f'per sample [us]: {out}')
    return out


def batch_speed(quick: bool) -> dict:
    """Plant steps per second of the sweep's closed loop on one core: one case at a time
    (``simulation.simulate``, the reference) and a batch of cases at once (``batch``), for a
    switched and an H-infinity set-up, on random rigs of the Yamanaka box."""
    from threadpoolctl import threadpool_limits

    from aeropend_control.simulation import batch, simulate
    from aeropend_control.studies import sweep
    from aeropend_plant.rig import load_rig

    rig, dt = load_rig('yamanaka2024'), 1e-3
    n, seconds = (500, 1.0) if quick else (2000, 2.0)
    plants = sweep.random_rigs(rig, n, seed=1)
    profile, initial = sweep.eq17_profile(seconds)
    out = {}
    with threadpool_limits(1):
        for name, u0 in (('switched-published', None), ('hinf-integral', None)):
            alone = sweep.make_controller(name, u0, rig, dt)  # (designed before timing)
            t0 = time.perf_counter()
            simulate(plants[0], alone, profile.value, seconds, dt, theta_init=initial)
            one = seconds / dt / (time.perf_counter() - t0)
            controller = batch.batch_controller(sweep.make_controller(name, u0, rig, dt), n)
            t0 = time.perf_counter()
            batch.simulate(
                batch.RigArrays.of(plants),
                controller,
                profile.value,
                seconds,
                dt,
                theta_init=initial,
            )
            many = n * seconds / dt / (time.perf_counter() - t0)
            out[name] = {
                'per_case_steps_per_s': round(one),
                'batch_steps_per_s': round(many),
                'batch_size': n,
                'ratio': round(many / one, 1),
            }
            print(
                f'batch, {name:18s}: {many:9.0f} plant steps/s in batches of {n}, one at a '
                f'time {one:7.0f}: {many / one:.0f}x (one core)'
            )
    return out


def machine() -> dict:
    model = next(
        (
            line.split(':', 1)[1].strip()
            for line in Path('/proc/cpuinfo').read_text().splitlines()
            if line.startswith('model name')
        ),
        platform.processor(),
    )
    import importlib.metadata as md

    return {
        'cpu': model,
        'cores': os.cpu_count(),
        'python': platform.python_version(),
        'rclpy': md.version('ros-jazzy-rclpy'),
        'kernel': platform.release(),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='aeropend bench', description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='10 s realtime runs, fewer steps')
    ap.add_argument('--json', action='store_true', help='only the JSON line')
    ap.add_argument(
        '--duration',
        type=float,
        default=None,
        help='seconds of each realtime run (60; 10 with --quick)',
    )
    args = ap.parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        ap.error(f'--duration must be > 0, got {args.duration}')
    if args.json:
        sys.stdout = open(os.devnull, 'w')  # the figures' lines; the JSON goes to the real one
    from aeropend_msgs_util.runtime.isolation import claim_domain

    domain = claim_domain()
    seconds = args.duration or (10.0 if args.quick else 60.0)
    result = {'machine': machine(), 'quick': args.quick, 'realtime_seconds': seconds}
    result['kernels_us'] = kernels_us()
    result.update(lockstep(3000 if args.quick else 10000, domain))
    result['realtime'] = realtime(seconds, domain)
    result['first_output_s'] = first_output(domain, 1 if args.quick else 3)
    result['hinf_synthesis_s'] = round(hinf_synthesis_s(), 4)
    result['lmi_design_s'] = round(lmi_design_s(), 4)
    result['bag_read_msgs_per_s'] = round(bag_read_msgs_per_s(), 0)
    result['batch'] = batch_speed(args.quick)
    sys.stdout = sys.__stdout__
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
