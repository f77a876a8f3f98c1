"""A bare-rclpy chain of the aeropend loop's topology, as the yardstick of ``aeropend bench``:
the same topics, message types and QoS, no math, no checks.

The plant publishes ``encoder`` (JointState) and ``/clock``; the reference answers each
/clock tick with a JointState; the controller pairs encoder and reference by stamp and
publishes ``torque_command``; the motor answers with ``applied_torque`` and
``motor_voltages``; a recorder takes all six topics through raw subscriptions (counting
them). Reliable, volatile, keep-last 100. Every node runs in an EventsExecutor spun with
``spin_once(timeout_sec=...)``.

- lockstep: the plant publishes step k+1 when the applied torque stamped k arrives;
- realtime: the plant publishes on a 1/rate wall timer, holding the newest torque, and
  measures late periods and sensor-to-actuator latency as the project's plant does
  (``aeropend_msgs_util.loopstats``).

    python benchmarks/bare_chain.py lockstep one|procs STEPS
    python benchmarks/bare_chain.py realtime one|procs SECONDS
    python benchmarks/bare_chain.py role NAME          (one role; used by procs)

Prints one JSON line.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from aeropend_msgs_util.loopstats import LoopStats

QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
DT_NS = 1_000_000
#: realtime: seconds run before the figures count (the project's graph is measured so too)
WARM_UP_S = 2.0
ROLES = ('reference', 'controller', 'motor', 'recorder')
TOPICS = (
    ('encoder', JointState),
    ('reference', JointState),
    ('torque_command', JointState),
    ('applied_torque', JointState),
    ('motor_voltages', JointState),
    ('/clock', Clock),
)


def _stamped(ns: int, names, position=(), effort=()) -> JointState:
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    m.name, m.position, m.effort = list(names), list(position), list(effort)
    return m


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Plant(Node):
    def __init__(self, realtime: bool, limit: int):
        super().__init__('plant')
        self.realtime, self.limit = realtime, limit
        self.k, self.done, self.t0, self.t1 = 0, False, None, None
        self.stats = LoopStats()
        self.warm = None
        self.encoder = self.create_publisher(JointState, 'encoder', QOS)
        self.clock = self.create_publisher(Clock, '/clock', QOS)
        self.create_subscription(JointState, 'applied_torque', self.on_torque, QOS)

    def publish(self) -> None:
        ns = self.k * DT_NS
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(ns, 1_000_000_000)
        self.clock.publish(c)
        self.encoder.publish(_stamped(ns, ['pivot'], position=[0.001 * self.k]))
        self.stats.published_sample(self.k, time.monotonic_ns())

    def start(self) -> None:
        self.t0 = time.monotonic()
        if self.realtime:
            self.create_timer(DT_NS / 1e9, self.tick)
        else:
            self.publish()

    def tick(self) -> None:
        if self.done:
            return
        if self.warm is None and time.monotonic() - self.t0 >= WARM_UP_S:
            self.warm = self.stats.snapshot()  # figures from here on
        if time.monotonic() - self.t0 >= self.limit + WARM_UP_S:
            self.t1, self.done = time.monotonic(), True
            return
        self.k += 1
        self.publish()

    def on_torque(self, m: JointState) -> None:
        k = _ns(m.header.stamp) // DT_NS
        if self.realtime:
            self.stats.answered(k, self.k, time.monotonic_ns())
            return
        if k != self.k or self.done:
            return
        if self.k + 1 >= self.limit:
            self.t1, self.done = time.monotonic(), True
            return
        self.k += 1
        self.publish()


class Reference(Node):
    def __init__(self):
        super().__init__('reference')
        self.pub = self.create_publisher(JointState, 'reference', QOS)
        self.create_subscription(Clock, '/clock', self.on_clock, QOS)

    def on_clock(self, c: Clock) -> None:
        self.pub.publish(_stamped(_ns(c.clock), ['pivot'], position=[3.14]))


class Controller(Node):
    def __init__(self):
        super().__init__('controller')
        self.waiting = ({}, {})  # encoder stamps, reference stamps not yet paired
        self.pub = self.create_publisher(JointState, 'torque_command', QOS)
        self.create_subscription(JointState, 'encoder', lambda m: self.on(m, 0), QOS)
        self.create_subscription(JointState, 'reference', lambda m: self.on(m, 1), QOS)

    def on(self, m: JointState, side: int) -> None:
        ns = _ns(m.header.stamp)
        other = self.waiting[1 - side]
        if ns in other:
            del other[ns]
            self.pub.publish(_stamped(ns, ['pivot'], effort=[0.5]))
        else:
            self.waiting[side][ns] = True


class Motor(Node):
    def __init__(self):
        super().__init__('motor')
        self.torque = self.create_publisher(JointState, 'applied_torque', QOS)
        self.volts = self.create_publisher(JointState, 'motor_voltages', QOS)
        self.create_subscription(JointState, 'torque_command', self.on, QOS)

    def on(self, m: JointState) -> None:
        ns = _ns(m.header.stamp)
        self.volts.publish(_stamped(ns, ['left_motor', 'right_motor'], effort=[10.0, 0.0]))
        self.torque.publish(_stamped(ns, ['pivot'], effort=[m.effort[0]]))


class Recorder(Node):
    def __init__(self):
        super().__init__('recorder')
        self.count = 0
        for name, kind in TOPICS:
            self.create_subscription(kind, name, self.on, QOS, raw=True)

    def on(self, data: bytes) -> None:
        self.count += 1


NODES = {'reference': Reference, 'controller': Controller, 'motor': Motor, 'recorder': Recorder}


def _spin_until(executor, condition, timeout: float) -> bool:
    end = time.monotonic() + timeout
    from rclpy.task import Future

    never = Future()
    while not condition():
        if time.monotonic() > end:
            return False
        if os.environ.get('SPIN') == 'future':
            executor.spin_until_future_complete(never, timeout_sec=0.01)
        else:
            executor.spin_once(timeout_sec=0.01)
    return True


def run(mode: str, layout: str, amount: float) -> dict:
    """``amount``: steps (lockstep) or seconds (realtime)."""
    realtime = mode == 'realtime'
    others = []
    if layout == 'procs':
        here = os.path.abspath(__file__)
        others = [subprocess.Popen([sys.executable, here, 'role', r]) for r in ROLES]
    rclpy.init()
    plant = Plant(realtime, int(amount))
    nodes = [plant] + ([NODES[r]() for r in ROLES] if layout == 'one' else [])
    executor = EventsExecutor()
    for n in nodes:
        executor.add_node(n)
    try:

        def matched():
            return (
                plant.encoder.get_subscription_count() >= 2
                and plant.clock.get_subscription_count() >= 2
                and plant.count_publishers('applied_torque') >= 1
            )

        if not _spin_until(executor, matched, 60.0):
            raise RuntimeError('bare chain: the graph did not match within 60 s')
        # the other endpoints (between the other processes) match too
        _spin_until(executor, lambda: False, 1.0 if others else 0.2)
        plant.start()
        _spin_until(executor, lambda: plant.done, amount * 10 + 60)
        _spin_until(executor, lambda: False, 0.2)  # the last answers
        wall = plant.t1 - plant.t0 - (WARM_UP_S if realtime else 0.0)
        out = {'bare': True, 'mode': mode, 'layout': layout, 'wall_s': round(wall, 3)}
        if realtime:
            out.update(LoopStats.figures(plant.stats.snapshot(), plant.warm))
        else:
            out.update(steps=plant.k + 1, steps_per_s=round((plant.k + 1) / wall, 1))
        return out
    finally:
        for p in others:
            p.terminate()
        for p in others:
            p.wait()
        executor.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def role(name: str) -> None:
    rclpy.init()
    node = NODES[name]()
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, Exception):
        pass


if __name__ == '__main__':
    if sys.argv[1] == 'role':
        role(sys.argv[2])
    else:
        print(json.dumps(run(sys.argv[1], sys.argv[2], float(sys.argv[3]))))
