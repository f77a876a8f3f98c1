"""Benchmarks: print figures, assert nothing (speed targets live here, not in the tests).

    .venv/bin/python benchmarks/run.py [--duration S]

- lockstep loop rate through ROS (steps per wall second), in one process and as
  separate processes, recorded;
- H-infinity synthesis time (central and gamma-optimal), LMI design time (Clarabel);
- replay throughput with a recorder attached;
- the per-sample cost of the ROS-free pieces (model step, motor allocation, controller).
"""

import argparse
import dataclasses
import os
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
    bench_design()
    bench_lmi()
    bench_loop(args.duration)
    bench_replay(args.duration)
