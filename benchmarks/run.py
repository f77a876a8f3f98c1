"""Benchmarks: print figures, assert nothing (speed targets live here, not in the tests).

    .venv/bin/python benchmarks/run.py [--duration S]

- lockstep loop rate through ROS (steps per wall second), in one process and as
  separate processes, recorded;
- H-infinity synthesis time (central and gamma-optimal), LMI design time (Clarabel);
- replay throughput with a recorder attached;
- reading a 60 s, 1 kHz bag for analysis (``analysis.load_series``);
- the per-sample cost of the ROS-free pieces (model step, motor allocation, controller).
"""

import argparse
import dataclasses
import math
import os
import struct
import tempfile
import time
import timeit
from pathlib import Path

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(10 + os.getpid() % 90))


def bench_loop(duration: float) -> None:
    from aeropend_control.scenario import load_scenario, run
    sc = dataclasses.replace(load_scenario('breganon-pi-step'), duration=duration)
    steps = int(round(duration * 1000))
    for in_process in (True, False):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.monotonic()
            run(sc, Path(tmp), in_process=in_process, log=lambda *_: None)
            wall = time.monotonic() - t0
        label = 'one process' if in_process else 'separate processes'
        print(f'lockstep loop, {label:18s}: {steps / wall:7.0f} steps/s '
              f'({wall:.1f} s wall for {duration:g} s of sim time, including start-up)')


def bench_design() -> None:
    from aeropend_control import hinf
    from aeropend_plant.rig import load_rig
    rig = load_rig('breganon2021')
    for name in ('central', 'optimal'):
        n = 5
        t = timeit.timeit(lambda: hinf.design(name, rig.J, rig.b), number=n) / n
        print(f'H-infinity {name:8s} synthesis: {t * 1e3:7.1f} ms')


def bench_lmi() -> None:
    from aeropend_control import switched
    from aeropend_plant.rig import load_rig
    for rig_name in ('yamanaka2024', 'breganon2021'):
        rig = load_rig(rig_name)
        runs = []
        for _ in range(5):
            t0 = time.perf_counter()
            d = switched.design_for_rig(rig)
            runs.append((d.solve_time_s, time.perf_counter() - t0))
        solve = sorted(r[0] for r in runs)[2]
        total = sorted(r[1] for r in runs)[2]
        print(f'LMI design {rig_name:13s}: {solve * 1e3:6.1f} ms in {d.solver}, '
              f'{total * 1e3:6.1f} ms with cvxpy set-up (median of 5)')


def bench_replay(duration: float) -> None:
    from aeropend_control.scenario import load_scenario, run
    from aeropend_msgs_util.replay import replay
    sc = dataclasses.replace(load_scenario('breganon-pi-step'), duration=duration)
    with tempfile.TemporaryDirectory() as tmp:
        bag = run(sc, Path(tmp) / 'src', in_process=True, log=lambda *_: None)
        for rate in (1.0, 10.0):
            t0 = time.monotonic()
            counts = replay(bag, rate=rate, record=Path(tmp) / f'rec{rate:g}',
                            log=lambda *_: None)
            wall = time.monotonic() - t0
            print(f'replay at rate {rate:4g} with --record: {counts["published"] / wall:7.0f} '
                  f'messages/s ({wall:.1f} s for {duration:g} s of bag, {counts["published"]} '
                  f'messages, all recorded: {counts["recorded"] == counts["published"]})')


def write_synthetic_bag(bag_dir: Path, seconds: float = 60.0, rate_hz: int = 1000) -> int:
    """A bag shaped like a recorded H-infinity/switched run: /clock and six graph topics
    (five JointState, one Int32) at ``rate_hz``, CDR from aeropend_msgs_util.cdr's
    encoders (mcap_ros2's bytes, which rosbags reads too). Returns the message count."""
    from aeropend_msgs_util import cdr
    from aeropend_msgs_util.bag import BagWriter
    js, ns = 'sensor_msgs/msg/JointState', '/bench'
    with BagWriter(bag_dir) as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for topic in ('encoder', 'reference', 'torque_command', 'applied_torque',
                      'motor_voltages'):
            bag.add_topic(f'{ns}/{topic}', js)
        bag.add_topic(f'{ns}/switching_index', 'std_msgs/msg/Int32')
        for k in range(int(seconds * rate_hz)):
            t_ns = k * (1_000_000_000 // rate_hz)
            sec, nanosec = divmod(t_ns, 1_000_000_000)
            y, u = math.sin(k * 1e-3), 0.1 * math.cos(k * 1e-3)
            bag.write('/clock', b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nanosec), t_ns)
            for topic, kw in (('encoder', {'position': [y]}), ('reference', {'position': [1.0]}),
                              ('torque_command', {'effort': [u]}),
                              ('applied_torque', {'effort': [u]}),
                              ('motor_voltages', {'effort': [max(u, 0) * 20, 0.0]})):
                names = ['left_motor', 'right_motor'] if topic == 'motor_voltages' else ['pivot']
                bag.write(f'{ns}/{topic}', cdr.encode_joint_state(sec, nanosec, name=names, **kw),
                          t_ns)
            bag.write(f'{ns}/switching_index', cdr.encode_int32(1 + k % 8), t_ns)
        return bag.message_count


def bench_bag_read(seconds: float = 60.0) -> None:
    """Messages per second that ``analysis.load_series`` reads from a 60 s, 1 kHz bag."""
    from aeropend_control.analysis import load_series
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bag'
        count = write_synthetic_bag(bag, seconds)
        size = (bag / 'bag_0.mcap').stat().st_size
        runs = []
        for _ in range(3):
            t0 = time.perf_counter()
            series = load_series(bag)
            runs.append(time.perf_counter() - t0)
        wall = sorted(runs)[1]
    print(f'bag_read_msgs_per_s: {count / wall:9.0f} ({count} messages, {size / 1e6:.0f} MB, '
          f'{seconds:g} s at 1 kHz, read by load_series in {wall:.2f} s, median of 3; '
          f'{len(series["encoder"].t)} encoder samples)')


def bench_kernels() -> None:
    from aeropend_control import hinf
    from aeropend_plant.model import Pendulum
    from aeropend_plant.motor import MotorAllocator
    from aeropend_plant.rig import load_rig
    rig = load_rig('breganon2021')
    p = Pendulum(rig, 0.1, 0.0, 10)
    m = MotorAllocator('differential', left_fit=rig.left_fit, right_fit=rig.right_fit)
    c = hinf.DiscreteController(*hinf.discretize(hinf.published_design(), 1e-3))
    n = 2000
    for label, fn in (('plant sample (RK4, 10 substeps)', lambda: p.advance(0.1, 1e-3)),
                      ('motor allocation', lambda: m.allocate(0.3)),
                      ('H-infinity controller step', lambda: c.step(0.01))):
        print(f'{label:34s}: {timeit.timeit(fn, number=n) / n * 1e6:7.1f} us')


if __name__ == '__main__':
    ap = argparse.ArgumentParser()
    ap.add_argument('--duration', type=float, default=3.0)
    args = ap.parse_args()
    bench_kernels()
    bench_bag_read()
    bench_design()
    bench_lmi()
    bench_loop(args.duration)
    bench_replay(args.duration)
