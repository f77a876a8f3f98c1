"""Time going backwards (a restarted plant, a looping replay), a lost first sample, and a
torque that stops coming in realtime: every consumer starts over or fails safe, none
goes silent. A new timeline is followed once the clock (or a few samples) confirm it."""

import math

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from aeropend_control.nodes.selector_node import SelectorNode
from aeropend_msgs_util.runtime.messages import NS_PER_S, clock, joint_state, stamp_ns
from aeropend_msgs_util.runtime.qos import CLOCK_QOS, CONTROL_QOS
from aeropend_plant.nodes.motor_node import MotorNode
from aeropend_plant.nodes.plant_node import PlantNode

from inprocess import ProbedHinf, params, spin_until

MS = 1_000_000


def _graph(context, *nodes):
    executor = SingleThreadedExecutor(context=context)
    for n in nodes:
        executor.add_node(n)
    return executor


class _ControllerBench(ProbedHinf):
    """An H-infinity controller node (lockstep) with a probe that publishes its encoder
    and reference and hears its commands as (stamp, torque)."""

    def sample(self, ns, theta, r=0.5):
        """Reference and encoder of one instant; returns once it is answered."""
        n = len(self.out)
        self.reference.publish(joint_state(ns, position=[r]))
        self.encoder.publish(joint_state(ns, position=[theta]))
        spin_until(self.executor, lambda: len(self.out) > n, 'the command')
        return self.out[-1]

    def close(self):
        self.executor.shutdown()
        for n in (self.node, self.probe):
            n.destroy_node()


def test_controller_starts_over_when_the_encoder_time_jumps_back(context):
    bench = _ControllerBench(context)
    hinf, out, executor = bench.node, bench.out, bench.executor
    try:
        thetas = [0.0002 * k * k for k in range(40)]  # a rod rising towards the reference
        refs = [0.5 + 0.01 * k for k in range(40)]  # a ramp: a stale one would show

        def one_pass(encoder_first):
            # One order per pass, enforced: each sample reaches the controller before the
            # other one is published. The jump back to 0 of one stream is held until the
            # other, which follows the same clock, jumps too: that confirms it.
            start = len(out)
            for k, (th, r) in enumerate(zip(thetas, refs, strict=True)):
                ref, enc = joint_state(k * MS, position=[r]), joint_state(k * MS, position=[th])
                if encoder_first:
                    bench.encoder.publish(enc)
                    spin_until(executor, lambda: hinf.encoder_in.newest_seen == k * MS, 'encoder')
                    bench.reference.publish(ref)
                else:
                    bench.reference.publish(ref)
                    spin_until(executor, lambda: k * MS in hinf.references, 'reference')
                    bench.encoder.publish(enc)
                spin_until(executor, lambda: len(out) == start + k + 1, 'the command')
            return out[start:]

        first = one_pass(encoder_first=False)
        # The same samples from t = 0 again, as a looping replay, each encoder sample now
        # ahead of its reference: the old timeline's references must not stand in.
        again = one_pass(encoder_first=True)
        # From its initial state again, the controller answers exactly as the first time
        # (without the restart it would ignore every older stamp and go silent).
        assert again == first
        assert len({tau for _, tau in first}) > 30  # a live controller, not a constant
    finally:
        bench.close()


def test_a_lost_first_reference_does_not_silence_the_controller(context):
    # The reference for t = 0 never arrives (published before a reader matched); the one
    # for t = 1 ms does. The controller answers t = 0 with it instead of waiting forever.
    bench = _ControllerBench(context)
    try:
        bench.encoder.publish(joint_state(0, position=[0.0]))
        bench.reference.publish(joint_state(1 * MS, position=[math.pi]))
        bench.encoder.publish(joint_state(1 * MS, position=[0.0]))
        spin_until(bench.executor, lambda: len(bench.out) == 2, 'both samples answered')
        assert [stamp for stamp, _ in bench.out] == [0, 1 * MS]
    finally:
        bench.close()


def test_selector_forwards_again_after_time_goes_backwards(context):
    selector = SelectorNode(context=context, parameter_overrides=params(use_sim_time=True))
    probe = rclpy.create_node('probe', context=context)
    forwarded = []
    probe.create_subscription(
        JointState, 'torque_command', lambda m: forwarded.append(stamp_ns(m)), CONTROL_QOS
    )
    hinf_cmd = probe.create_publisher(JointState, 'hinf/torque_command', CONTROL_QOS)
    executor = _graph(context, selector, probe)
    try:
        spin_until(
            executor,
            lambda: hinf_cmd.get_subscription_count() and probe.count_publishers('torque_command'),
            'discovery',
        )
        stamps = [k * MS for k in range(10)]
        for ns in stamps + stamps:
            hinf_cmd.publish(joint_state(ns, effort=[0.1]))
        spin_until(executor, lambda: len(forwarded) == 20, 'both passes forwarded')
        assert forwarded == stamps + stamps
    finally:
        executor.shutdown()
        for n in (selector, probe):
            n.destroy_node()


def test_a_lagging_controller_is_not_a_time_jump(context):
    # Switched is two samples behind hinf when the selector switches to it: its commands
    # up to the last forwarded stamp are dropped, not taken for a new timeline, so the
    # forwarded stamps never repeat or go back.
    selector = SelectorNode(
        context=context, parameter_overrides=params(use_sim_time=True, ready_timeout=0.05)
    )
    probe = rclpy.create_node('probe', context=context)
    forwarded = []
    probe.create_subscription(
        JointState, 'torque_command', lambda m: forwarded.append(stamp_ns(m)), CONTROL_QOS
    )
    pubs = {
        c: probe.create_publisher(JointState, f'{c}/torque_command', CONTROL_QOS)
        for c in ('hinf', 'switched')
    }
    executor = _graph(context, selector, probe)
    try:
        spin_until(
            executor,
            lambda: (
                all(p.get_subscription_count() for p in pubs.values())
                and probe.count_publishers('torque_command')
            ),
            'discovery',
        )
        for k in range(10):
            pubs['hinf'].publish(joint_state(k * MS, effort=[0.1]))
            if k >= 2:
                pubs['switched'].publish(joint_state((k - 2) * MS, effort=[0.2]))
        spin_until(
            executor,
            lambda: len(forwarded) == 10 and selector.latest.get('switched', (0,))[0] == 7 * MS,
            'hinf forwarded',
        )
        (r,) = selector.set_parameters([Parameter('active_controller', value='switched')])
        assert r.successful, r.reason
        for k in range(8, 14):
            pubs['switched'].publish(joint_state(k * MS, effort=[0.2]))
        spin_until(executor, lambda: forwarded[-1:] == [13 * MS], 'switched forwarded')
        assert forwarded == [k * MS for k in range(14)]
    finally:
        executor.shutdown()
        for n in (selector, probe):
            n.destroy_node()


class _MotorBench:
    """A motor node with a probe that plays /clock and torque_command to it and hears
    its applied_torque; each call waits for the motor's reaction."""

    def __init__(self, context):
        self.motor = MotorNode(
            context=context, parameter_overrides=params(use_sim_time=True, watchdog_timeout=0.05)
        )
        self.probe = rclpy.create_node('probe', context=context)
        self.applied = []
        self.probe.create_subscription(
            JointState,
            'applied_torque',
            lambda m: self.applied.append((stamp_ns(m), m.effort[0])),
            CONTROL_QOS,
        )
        self.clock_pub = self.probe.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
        self.command_pub = self.probe.create_publisher(JointState, 'torque_command', CONTROL_QOS)
        self.executor = _graph(context, self.motor, self.probe)
        spin_until(
            self.executor,
            lambda: (
                self.clock_pub.get_subscription_count()
                and self.command_pub.get_subscription_count()
                and self.probe.count_publishers('applied_torque')
            ),
            'discovery',
        )

    def tick(self, ns, trips):
        """Publish /clock; a tripping tick answers zero torque, any other nothing."""
        n = len(self.applied)
        self.clock_pub.publish(clock(ns))
        spin_until(
            self.executor,
            lambda: len(self.applied) > n if trips else self.motor.previous_tick == ns,
            'the tick',
        )
        return self.applied[-1] if trips else None

    def send(self, ns, tau):
        """Publish a command; return the applied torque it produced."""
        n = len(self.applied)
        self.command_pub.publish(joint_state(ns, effort=[tau]))
        spin_until(self.executor, lambda: len(self.applied) > n, 'the applied torque')
        return self.applied[-1]

    def close(self):
        self.executor.shutdown()
        for n in (self.motor, self.probe):
            n.destroy_node()


def test_motor_obeys_and_guards_the_new_timeline_after_a_jump_back(context):
    bench = _MotorBench(context)
    try:
        bench.tick(2000 * MS, trips=True)  # no command yet
        # (unclamped, the applied torque is the command itself)
        assert bench.send(2000 * MS, 0.2) == (2000 * MS, 0.2)
        bench.tick(0, trips=False)  # time starts over (a restarted plant)
        assert bench.send(0, 0.1) == (0, pytest.approx(0.1, abs=1e-12)), (
            'a command of the new timeline must be obeyed'
        )
        # And the watchdog guards the new timeline: no command for 0.16 s trips it (the
        # timeout is 0.05 s plus one 0.06 s clock period; it would stay quiet if it still
        # compared against the old t = 2 s command).
        bench.tick(100 * MS, trips=False)
        assert bench.tick(160 * MS, trips=True) == (160 * MS, 0.0)
        assert bench.motor.tripped
    finally:
        bench.close()


def test_motor_holds_a_command_that_goes_back_until_the_clock_does_and_refuses_stragglers(context):
    bench = _MotorBench(context)
    try:
        bench.tick(1000 * MS, trips=True)
        for k in range(1000, 1003):  # a running loop at 1 kHz
            assert bench.send(k * MS, 0.2)[0] == k * MS
            bench.tick((k + 1) * MS, trips=False)
        # The new timeline's first command comes before the /clock that says so: held,
        # not obeyed on its own word ...
        n = len(bench.applied)
        bench.command_pub.publish(joint_state(0, effort=[0.1]))
        spin_until(bench.executor, lambda: bench.motor.command_in.timeline.held, 'held')
        assert len(bench.applied) == n
        # ... and obeyed once the clock says time went back too
        bench.clock_pub.publish(clock(0))
        spin_until(
            bench.executor,
            lambda: (0, pytest.approx(0.1, abs=1e-12)) in bench.applied[n:],
            'the held command obeyed',
        )
        # An old-timeline command still in flight after the clock went back is refused
        # (far from the new timeline and from the clock), and the watchdog trips.
        bench.command_pub.publish(joint_state(1003 * MS, effort=[0.3]))
        spin_until(bench.executor, lambda: bench.motor.command_in.timeline.held, 'held')
        for k in range(1, 70):
            bench.clock_pub.publish(clock(k * MS))
        spin_until(bench.executor, lambda: bench.motor.tripped, 'the watchdog')
        assert all(tau != 0.3 for _, tau in bench.applied)
    finally:
        bench.close()


def test_realtime_plant_does_not_hold_a_stale_torque(context):
    plant = PlantNode(
        context=context,
        parameter_overrides=params(
            mode='realtime', rate_hz=200.0, torque_timeout=0.1, initial_angle=0.5
        ),
    )
    probe = rclpy.create_node('probe', context=context)
    torque = probe.create_publisher(JointState, 'applied_torque', CONTROL_QOS)
    executor = _graph(context, plant, probe)
    try:
        spin_until(
            executor,
            lambda: plant.started and torque.get_subscription_count(),
            'the plant to start',
        )
        stamp = plant.t_ns
        torque.publish(joint_state(stamp, effort=[0.3]))  # then the motor node dies
        spin_until(
            executor,
            lambda: plant.tau_stamp == stamp and plant.tau == 0.3 or plant.t_ns > stamp + 100 * MS,
            'the torque to arrive',
        )
        assert plant.tau == 0.3, 'the torque arrived late; the timeout would have dropped it'
        spin_until(executor, lambda: plant.t_ns > stamp + 150 * MS, '150 ms of sim time')
        assert plant.tau == 0.0  # dropped after torque_timeout: the rod is unpowered
        assert plant.t_ns / NS_PER_S > 0.15
    finally:
        executor.shutdown()
        for n in (plant, probe):
            n.destroy_node()


def test_realtime_plant_says_unpowered_by_the_torque_stamp_not_its_value(context):
    """A motor whose last word was 0 N m (its motors off, or a clamp) and then died leaves
    the rod unpowered, and the plant says so; a motor delivering 0 N m again is back. (By
    the value, a dead motor that last said 0 went unnoticed: nothing logged, diagnostics
    OK, and no 'applied torque again' when it came back.)"""
    plant = PlantNode(
        context=context,
        parameter_overrides=params(
            mode='realtime', rate_hz=200.0, torque_timeout=0.1, initial_angle=0.5
        ),
    )
    probe = rclpy.create_node('probe', context=context)
    torque = probe.create_publisher(JointState, 'applied_torque', CONTROL_QOS)
    executor = _graph(context, plant, probe)
    unpowered = 'unpowered: no applied torque'
    try:
        spin_until(
            executor,
            lambda: plant.started and torque.get_subscription_count(),
            'the plant to start',
        )
        stamp = plant.t_ns
        torque.publish(joint_state(stamp, effort=[0.0]))  # motors off, then it dies
        # (a plant alone says unpowered, 'none yet', from 0.1 s on: wait for it to run on
        # this torque, so that what follows is the dead motor's doing)
        spin_until(
            executor,
            lambda: (
                plant.tau_stamp == stamp
                and plant.state.state == 'running'
                or plant.t_ns > stamp + 100 * MS
            ),
            'the torque to arrive',
        )
        assert plant.tau_stamp == stamp and plant.state.state == 'running', (
            'the torque arrived late'
        )
        spin_until(
            executor,
            lambda: plant.state.state == unpowered or plant.t_ns > stamp + 300 * MS,
            'the plant to say unpowered',
        )
        assert plant.state.state == unpowered
        stamp = plant.t_ns
        torque.publish(joint_state(stamp, effort=[0.0]))  # a motor delivering 0 N m
        spin_until(
            executor,
            lambda: plant.state.state == 'running' or plant.t_ns > stamp + 100 * MS,
            'the plant to say running',
        )
        assert plant.state.state == 'running'
    finally:
        executor.shutdown()
        for n in (plant, probe):
            n.destroy_node()
