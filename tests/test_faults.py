"""Faults on the inputs of the nodes (in-process, lockstep, so every answer is known):
implausible values, wrong joint names, one bad stamp, a second writer. Each is refused and
counted, and the node's state is untouched by it: the answers to the real samples are
the same, bit for bit, as without the fault."""

import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from aeropend_control import hinf
from aeropend_control.nodes.controller_node import STALL_NS
from aeropend_control.nodes.hinf_node import HinfNode
from aeropend_control.nodes.reference_node import ReferenceNode
from aeropend_msgs_util.runtime.messages import clock, joint_state, stamp_ns
from aeropend_msgs_util.runtime.qos import CLOCK_QOS, CONTROL_QOS
from aeropend_plant.nodes.motor_node import MotorNode

from inprocess import Capture, ProbedHinf, clock_bytes, params, spin_until

MS = 1_000_000


class _Controller(ProbedHinf):
    """A lockstep H-infinity node fed by a probe; ``run`` plays samples (stamp, theta)
    or injected faults and returns the commands as (stamp, torque)."""

    def __init__(self, context, k0=None, mode='lockstep'):
        self.k0 = K0 if k0 is None else k0  # the first sample's index: angles from 0.3 rad
        super().__init__(context, mode=mode)

    def run(self, script):
        for item in script:
            n_refused = self.node.encoder_in.tally.total()
            if item[0] == 'sample':
                _, k = item
                n = len(self.out)
                self.reference.publish(joint_state(k * MS, position=[math.pi]))
                self.encoder.publish(joint_state(k * MS, position=[0.3 + 0.001 * (k - self.k0)]))
                spin_until(self.executor, lambda: len(self.out) > n, f'the answer to {k}')
            else:  # a fault on the encoder: wait until it has been judged
                _, msg = item
                seen = self.node.encoder_in.newest_seen
                self.encoder.publish(msg)
                spin_until(
                    self.executor,
                    lambda: (
                        self.node.encoder_in.tally.total() > n_refused
                        or self.node.encoder_in.newest_seen != seen
                        or self.node.encoder_in.timeline.held
                    ),
                    'the fault judged',
                )
        return list(self.out)

    def close(self):
        self.executor.shutdown()
        for n in (self.node, self.probe):
            n.destroy_node()


K0 = 2000  # the samples run from t = 2 s, 1 kHz, a rod rising at 1 rad/s
AT = (K0 + 12) * MS  # where the fault comes: with the stamp of the next sample
FAULTS = {
    '1e300': joint_state(AT, position=[1e300]),
    'nan': joint_state(AT, position=[math.nan]),
    'wrong joint': joint_state(AT, ('wrist',), position=[0.31]),
    'glitch': joint_state(AT, position=[2.5]),  # 2000 rad/s from its neighbours
    'stamp 0': joint_state(0, position=[0.31]),
    'stamp 1 s back': joint_state(AT - 1_000_000_000, position=[0.31]),
    'stamp far ahead': joint_state(AT + 3_600_000 * MS, position=[0.31]),
    # a lone sample from the future: the real one then reads as a (small) jump back
    'stamp 1 ns ahead': joint_state(AT + 1, position=[0.31]),
    # and one from the past, 1 ns behind the last real sample
    'stamp 1 ns back': joint_state(AT - MS - 1, position=[0.31]),
}


@pytest.mark.parametrize('fault', sorted(FAULTS))
def test_an_encoder_fault_is_refused_and_changes_no_answer(context, fault):
    clean_script = [('sample', k) for k in range(K0, K0 + 25)]
    faulty_script = clean_script[:12] + [('fault', FAULTS[fault])] + clean_script[12:]
    bench = _Controller(context)
    try:
        faulty = bench.run(faulty_script)
        refused = bench.node.encoder_in.tally.as_dict()
        held_at_end = list(bench.node.encoder_in.timeline.held)
    finally:
        bench.close()
    bench = _Controller(context)
    try:
        clean = bench.run(clean_script)
    finally:
        bench.close()
    assert faulty == clean  # every real sample answered, each exactly as without the fault
    assert len(clean) == 25
    assert sum(refused.values()) == 1 and not held_at_end, refused


def test_a_second_writer_on_the_encoder_is_refused(context):
    bench = _Controller(context)
    rogue_node = rclpy.create_node('rogue', context=context)
    rogue = rogue_node.create_publisher(JointState, 'encoder', CONTROL_QOS)
    bench.executor.add_node(rogue_node)
    try:
        bench.run([('sample', k) for k in range(K0, K0 + 5)])
        spin_until(bench.executor, lambda: rogue.get_subscription_count(), 'the rogue matched')
        # the next stamp and a plausible angle, from another writer
        rogue.publish(joint_state((K0 + 5) * MS, position=[0.3051]))
        spin_until(
            bench.executor,
            lambda: bench.node.encoder_in.tally['second writer'] == 1,
            'the rogue refused',
        )
        out = bench.run([('sample', k) for k in range(K0 + 5, K0 + 10)])
        assert [s for s, _ in out] == [k * MS for k in range(K0, K0 + 10)]
    finally:
        bench.close()
        rogue_node.destroy_node()


def test_a_silent_writer_in_the_graph_leaves_a_loss_a_loss(context):
    # (issue 25: a SIGKILLed plant's writer stays in the graph for its lease; a restarted
    # plant's samples lost on the way, a reader held up, were refused as a "second writer"
    # and the reference published nothing for them. A silent writer of a live node is the
    # same to the reader: in the graph, publishing nothing.)
    node = ReferenceNode(context=context, parameter_overrides=params(use_sim_time=True))
    dead, plant = (rclpy.create_node(n, context=context) for n in ('dead_plant', 'plant'))
    for n in (dead, plant):  # (the plant's samples go in below, with their numbers)
        n.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
    executor = SingleThreadedExecutor(context=context)
    for n in (node, dead, plant):
        executor.add_node(n)
    node.pub = out = Capture('position')
    sub = node.clock_in.sub
    t0 = time.time_ns()
    try:
        spin_until(executor, lambda: sub.get_publisher_count() == 2, 'both writers')
        # the plant's writer at 1 kHz, numbers 201..400 lost between 200 and 401
        for seq in [*range(1, 201), *range(401, 421)]:
            info = {'publication_sequence_number': seq, 'source_timestamp': t0 + seq * MS}
            sub.callback(clock_bytes(seq * MS), info)
        assert node.clock_in.tally['second writer'] == 0 and node.clock_in.lost == 200
        assert [s for s, _ in out.out] == [k * MS for k in [*range(1, 201), *range(401, 421)]]
    finally:
        executor.shutdown()
        for n in (node, dead, plant):
            n.destroy_node()


class _Motor:
    """A motor node with /clock and a command writer of a probe's, and a second node that
    can write commands too."""

    def __init__(self, context):
        self.motor = MotorNode(context=context, parameter_overrides=params(use_sim_time=True))
        self.probe = rclpy.create_node('probe', context=context)
        self.rogue_node = rclpy.create_node('rogue', context=context)
        self.applied, self.volts = [], []
        self.probe.create_subscription(
            JointState,
            'applied_torque',
            lambda m: self.applied.append((stamp_ns(m), m.effort[0])),
            CONTROL_QOS,
        )
        self.probe.create_subscription(
            JointState, 'motor_voltages', lambda m: self.volts.append(list(m.effort)), CONTROL_QOS
        )
        self.clock = self.probe.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
        self.command = self.probe.create_publisher(JointState, 'torque_command', CONTROL_QOS)
        self.rogue = self.rogue_node.create_publisher(JointState, 'torque_command', CONTROL_QOS)
        self.executor = SingleThreadedExecutor(context=context)
        for n in (self.motor, self.probe, self.rogue_node):
            self.executor.add_node(n)
        spin_until(
            self.executor,
            lambda: (
                self.clock.get_subscription_count()
                and self.command.get_subscription_count()
                and self.rogue.get_subscription_count()
                and self.probe.count_publishers('applied_torque')
            ),
            'discovery',
        )

    def step(self, k, fault=None):
        """Tick k and the command for it (or a ``fault`` instead); returns the applied
        torques published for it."""
        n, refused = len(self.applied), self.motor.command_in.tally.total()
        self.clock.publish(clock(k * MS))
        spin_until(self.executor, lambda: self.motor.previous_tick == k * MS, 'the tick')
        if fault is None:
            self.command.publish(joint_state(k * MS, effort=[0.2]))
            spin_until(
                self.executor, lambda: any(s == k * MS for s, _ in self.applied[n:]), 'the answer'
            )
        else:
            self.command.publish(fault)
            spin_until(
                self.executor,
                lambda: self.motor.command_in.tally.total() > refused,
                'the fault refused',
            )
        return [a for a in self.applied[n:] if a[0] == k * MS]

    def close(self):
        self.executor.shutdown()
        for n in (self.motor, self.probe, self.rogue_node):
            n.destroy_node()


@pytest.mark.parametrize(
    'fault, reason',
    [
        (joint_state(3 * MS, effort=[1e300]), 'implausible'),
        (joint_state(3 * MS, effort=[-1e300]), 'implausible'),
        (joint_state(3 * MS, ('wrist',), effort=[0.5]), 'implausible'),
        # names and efforts of different lengths: whose effort is whose is unknown
        (joint_state(3 * MS, effort=[0.5, 0.5]), 'implausible'),
        (joint_state(3 * MS, ('pivot', 'wrist'), effort=[0.5]), 'implausible'),
        (joint_state(3 * MS, ('wrist', 'pivot'), effort=[0.5, 0.5, 0.5]), 'implausible'),
    ],
)
def test_a_command_fault_never_drives_the_motor(context, fault, reason):
    bench = _Motor(context)
    try:
        for k in range(3):
            assert bench.step(k) == [(k * MS, 0.2)]
        assert bench.step(3, fault) == []  # no answer: the watchdog covers it
        assert bench.motor.command_in.tally[reason] == 1
        assert max(v for vs in bench.volts for v in vs) < 5.0  # never near 24 V
        assert bench.step(4) == [(4 * MS, 0.2)]  # the stream goes on
    finally:
        bench.close()


def test_a_second_writer_on_torque_command_is_ignored(context):
    bench = _Motor(context)
    try:
        for k in range(3):
            bench.step(k)
        # a stray writer with plausible, current commands: refused, said, counted
        n = len(bench.applied)
        bench.rogue.publish(joint_state(3 * MS, effort=[0.9]))
        spin_until(
            bench.executor,
            lambda: bench.motor.command_in.tally['second writer'] == 1,
            'the second writer refused',
        )
        assert bench.step(3) == [(3 * MS, 0.2)]
        assert all(tau == 0.2 for _, tau in bench.applied[n:])
    finally:
        bench.close()


def test_conditional_integration_stops_the_state_going_further_into_the_limit():
    c = hinf.DiscreteController(*hinf.discretize(hinf.published_design(), 1e-3))
    free = hinf.DiscreteController(*hinf.discretize(hinf.published_design(), 1e-3))
    for _ in range(200):  # a constant error the actuator cannot follow
        c.step(1.0, limited=+1)
        free.step(1.0)
    u_limited, u_free = c.step(1.0, limited=+1), free.step(1.0)
    assert u_free > u_limited  # unconditioned, the output keeps growing
    # held: the output moves only by the direct term's share, not the state's
    assert abs(u_limited - c.step(1.0, limited=+1)) < 1e-12
    # a step back out of the limit is taken as usual
    assert c.step(-1.0, limited=+1) < u_limited
    assert np.all(np.isfinite(c.state))


def test_a_controller_started_into_a_long_running_graph_answers_at_once(context):
    # its first sample is stamped an hour into the run: the controller's own sample grid
    # is found in one step (counting up to it from 0 took a second per hour of sim time)
    hour = 3_600_000
    bench = _Controller(context, k0=hour)
    try:
        t0 = time.monotonic()
        out = bench.run([('sample', hour + k) for k in range(3)])
        assert [s for s, _ in out] == [(hour + k) * MS for k in range(3)]
        assert bench.node.grid.next_ns == (hour + 3) * MS
        assert time.monotonic() - t0 < 5.0
    finally:
        bench.close()


def test_hinf_conditions_its_integration_by_default_while_the_motors_are_off(context):
    # anti-windup is on by default: a motor that delivers nothing (its watchdog holds it
    # off) stops the H-infinity state from winding up (tests/test_hinf.py: why)
    bench = _Controller(context)
    try:
        assert bench.node.get_parameter('anti_windup').value is True
        applied = bench.probe.create_publisher(JointState, 'applied_torque', CONTROL_QOS)
        spin_until(bench.executor, lambda: applied.get_subscription_count(), 'discovery')
        for k in range(K0, K0 + 6):
            bench.run([('sample', k)])
            applied.publish(joint_state(k * MS, effort=[0.0]))
        # three shortfalls in a row, then every sample is computed limited
        assert bench.node.conditioned == 6 - 3 and bench.node.limited == 1
    finally:
        bench.close()


def test_a_controller_behind_a_selector_conditions_while_no_torque_reaches_the_rod(context):
    # A realtime hinf started behind the selector (output hinf/torque_command): no
    # forwarded command and no applied torque for STALL_S (Fast DDS matched the selector
    # and the motor 2.4 s late in a by-hand swap): nobody drives the rod, so it does not
    # integrate into the limit either, whoever is the active controller
    from inprocess import Feed, joint_bytes

    node = HinfNode(
        context=context,
        parameter_overrides=params(use_sim_time=True, output_topic='hinf/torque_command'),
    )
    try:
        feed = Feed()
        stall = STALL_NS // MS
        for k in range(stall + 10):
            feed.send(node.reference_in.sub, joint_bytes(k * MS, position=[math.pi]), 'ref')
            feed.send(node.encoder_in.sub, joint_bytes(k * MS, position=[0.0]), 'plant')
        assert node.unpowered and node.conditioned >= 5 and node.limited == 1
    finally:
        node.destroy_node()


def test_the_switched_node_conditions_its_integral_state_by_default(context):
    # issue 21: its anti_windup was declared and ignored. The motors give nothing (held
    # off), the rod 0.3 rad below r: after three shortfalls in a row xi is no longer
    # integrated into the limit, so the command stops growing (it grew k3 dt e, 1.6e-4
    # N m a sample, without)
    from aeropend_control.nodes.switched_node import SwitchedNode

    from inprocess import Capture, Feed, joint_bytes

    node = SwitchedNode(
        context=context,
        parameter_overrides=params(
            use_sim_time=True, gains='published', **{'rig.name': 'yamanaka2024'}
        ),
    )
    try:
        assert node.get_parameter('anti_windup').value is True
        out = node.torque_pub = Capture('effort')
        feed = Feed()
        for k in range(200):
            feed.send(node.reference_in.sub, joint_bytes(k * MS, position=[0.5235]), 'plant')
            feed.send(node.encoder_in.sub, joint_bytes(k * MS, position=[0.2235]), 'plant')
            feed.send(node.applied_in.sub, joint_bytes(k * MS, effort=[0.0]), 'motor')
        assert node.conditioned == 200 - 3 and node.limited == 1  # (after the first three)
        taus = [tau for _, tau in out.out]
        assert taus[-1] - taus[10] == 0.0 and taus[10] > 0.1
    finally:
        node.destroy_node()


def test_realtime_hinf_does_not_integrate_commands_no_motor_has_acknowledged(context):
    # By hand, Fast DDS now and then matches hinf and the motor seconds after each is up:
    # the commands go nowhere meanwhile, and integrating them wound the published K up
    # (the rod 0.23 rad short of pi 9 s after the step). No applied_torque for STALL_S of
    # answering counts as none delivered, as it does once a motor has gone.
    bench = _Controller(context, mode='realtime')
    try:
        bench.reference.publish(joint_state(K0 * MS, position=[math.pi]))
        spin_until(bench.executor, lambda: bench.node.references, 'the reference')
        stall = STALL_NS // MS
        # (none for STALL_S may be a motor not matched yet; then three shortfalls in a row)
        bench.run([('sample', K0 + k) for k in range(stall + 4)])
        assert bench.node.conditioned == 0
        bench.run([('sample', K0 + stall + 4 + k) for k in range(5)])
        assert bench.node.conditioned == 5 and bench.node.limited == 1
    finally:
        bench.close()
