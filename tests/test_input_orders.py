"""Inputs in every order: a node must survive, and keep serving its graph, whichever of its
inputs has its first samples first, stray out-of-line stamps included (issue 26: three
/torque_command samples stamped 5, 6 and 1 s, published before any encoder sample,
killed a controller started for the swap).

Every input of every node is judged against another one (a controller's torques against
its encoder, its encoder and reference against each other, the selector's controllers
against each other, the motor's commands against /clock, the plant's torques against its
own clock). Each test here delivers the early samples of each input in every order,
then the graph's own stream, and checks the node neither raised nor stopped answering.

Samples go through each subscription's own callback, with the message info the
executor gives it (publication sequence numbers per writer), in the order the test sets:
DDS keeps no order across topics, so over the wire the order could not be chosen. One
test does it over DDS as the issue did, to show that path is the one tested.
"""

from __future__ import annotations

import functools
import itertools
import math

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from aeropend_control.nodes.hinf_node import HinfNode
from aeropend_control.nodes.selector_node import SelectorNode
from aeropend_control.nodes.switched_node import SwitchedNode
from aeropend_msgs_util.runtime.messages import joint_state
from aeropend_msgs_util.runtime.qos import CONTROL_QOS
from aeropend_plant.nodes.motor_node import MotorNode
from aeropend_plant.nodes.viz_node import VizNode

from inprocess import Capture, Feed, clock_bytes, joint_bytes, params, spin_until

S, MS = 1_000_000_000, 1_000_000
#: the issue's stray samples: stamps 5, 6 and 1 s (the last one out of line)
STRAY = (5 * S, 6 * S, 1 * S)
#: the graph's own stream starts at t = 0 (a graph started after the strays) or 100 s (a
#: graph running for long, the strays stamped in its past)
STARTS = {'graph from 0 s': 0, 'graph at 100 s': 100 * S}
LOOP = 40  # samples of the graph's stream, at 1 kHz


# -- controllers ----------------------------------------------------------------------------

CONTROLLERS = {
    'hinf': lambda ctx, mode: HinfNode(
        context=ctx,
        parameter_overrides=params(
            use_sim_time=True, mode=mode, output_topic='hinf/torque_command', design='published'
        ),
    ),
    'switched': lambda ctx, mode: SwitchedNode(
        context=ctx,
        parameter_overrides=params(
            use_sim_time=True,
            mode=mode,
            output_topic='switched/torque_command',
            gains='published',
            anti_windup=True,
            **{'rig.name': 'yamanaka2024'},
        ),
    ),
}
INPUTS = ('encoder', 'reference', 'forwarded', 'applied')


def _theta(k: int) -> float:
    return 0.3 + 0.001 * k  # a rod rising at 1 rad/s


def _controller_run(context, name: str, mode: str, start_ns: int, early) -> list:
    """The controller's commands on the graph's stream, after the stray samples of each
    input in ``early`` (in that order), as (stamp, torque). The graph's stream: per
    sample, reference, encoder, then (the controller being the active one) the selector's
    forwarded command and the motor's applied torque of its answer."""
    node = CONTROLLERS[name](context, mode)
    try:
        out = node.torque_pub = Capture('effort')
        subs = {
            'encoder': node.encoder_in.sub,
            'reference': node.reference_in.sub,
            'forwarded': node.forwarded_in.sub,
            'applied': node.applied_in.sub,
        }
        feed = Feed()
        for which in early:
            for stamp in STRAY:
                value = (
                    {'position': [0.31]}
                    if which in ('encoder', 'reference')
                    else {'effort': [0.1]}
                )
                feed.send(subs[which], joint_bytes(stamp, **value), 'stray')
        start = len(out.out)
        for k in range(LOOP):
            ns = start_ns + k * MS
            feed.send(subs['reference'], joint_bytes(ns, position=[0.5]), 'graph')
            feed.send(subs['encoder'], joint_bytes(ns, position=[_theta(k)]), 'graph')
            answers = [(s, tau) for s, tau in out.out[start:] if s == ns]
            for s, tau in answers[-1:]:
                feed.send(subs['forwarded'], joint_bytes(s, effort=[tau]), 'graph')
                feed.send(subs['applied'], joint_bytes(s, effort=[tau]), 'graph')
        return [(s, tau) for s, tau in out.out[start:] if s >= start_ns]
    finally:
        node.destroy_node()


@pytest.fixture(scope='module', autouse=True)
def published_gains_once():
    """The switched nodes here run the published gains, whose P comes from an LMI solve
    (about a second): solved once for the module, not for each of the hundred nodes."""
    from aeropend_control import switched

    solve = functools.lru_cache(maxsize=None)(switched.published_design)
    mp = pytest.MonkeyPatch()
    mp.setattr(switched, 'published_design', lambda **kw: solve(**kw))
    yield
    mp.undo()


@pytest.fixture(scope='module')
def clean_runs():
    """Each controller's answers with no stray sample at all, per mode and start."""
    rclpy_context = rclpy.context.Context()
    rclpy.init(context=rclpy_context)
    try:
        yield {
            (name, mode, start): _controller_run(rclpy_context, name, mode, start, ())
            for name in CONTROLLERS
            for mode in ('realtime', 'lockstep')
            for start in STARTS.values()
        }
    finally:
        rclpy.try_shutdown(context=rclpy_context)


@pytest.mark.parametrize('start', list(STARTS), ids=list(STARTS))
@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
@pytest.mark.parametrize('name', list(CONTROLLERS))
def test_a_controller_survives_its_inputs_in_every_order(context, clean_runs, name, mode, start):
    """For each of the 24 orders of the four inputs' stray samples, and for stray
    samples on one input only: the controller raises nothing and answers the graph's
    stream. In lockstep (every answer known) the strays change no answer at all once the
    graph's stream has started over from them; in realtime a stray reference can be the
    newest one at the first sample, so from the third sample on every one is answered."""
    start_ns = STARTS[start]
    clean = clean_runs[(name, mode, start_ns)]
    assert len(clean) == LOOP and len({tau for _, tau in clean}) > LOOP // 2
    orders = list(itertools.permutations(INPUTS)) + [(i,) for i in INPUTS]
    for order in orders:
        answers = _controller_run(context, name, mode, start_ns, order)
        stamps = {s for s, _ in answers}
        assert all(math.isfinite(tau) for _, tau in answers), order
        missing = [k for k in range(2, LOOP) if start_ns + k * MS not in stamps]
        assert not missing, f'{order}: samples {missing} of the graph not answered'
        if mode == 'lockstep' and start_ns == 0:
            assert answers == clean, order


def test_torque_commands_before_any_encoder_sample_over_dds(context):
    """The issue's reproduction, over DDS: /torque_command stamped 5, 6 and 1 s, published
    before any encoder sample, into a controller started for the swap (it listens to the
    forwarded command). Before the fix the third one raised in the subscription callback
    ("unsupported operand type(s) for -: 'int' and 'NoneType'") and the node died."""
    node = CONTROLLERS['hinf'](context, 'realtime')
    probe = rclpy.create_node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (node, probe):
        executor.add_node(n)
    try:
        pub = probe.create_publisher(JointState, 'torque_command', CONTROL_QOS)
        encoder = probe.create_publisher(JointState, 'encoder', CONTROL_QOS)
        reference = probe.create_publisher(JointState, 'reference', CONTROL_QOS)
        commands = []
        probe.create_subscription(
            JointState,
            'hinf/torque_command',
            lambda m: commands.append(m.header.stamp.sec),
            CONTROL_QOS,
        )
        spin_until(
            executor,
            lambda: (
                pub.get_subscription_count()
                and encoder.get_subscription_count()
                and reference.get_subscription_count()
                and probe.count_publishers('hinf/torque_command')
            ),
            'discovery',
        )
        for stamp in STRAY:
            pub.publish(joint_state(stamp, effort=[0.1]))
        spin_until(executor, lambda: node.forwarded_in.newest_seen == 1 * S, 'the strays')
        assert node.forwarded_in.timeline.held == [(1 * S, 0.1)]  # held: nothing says yet
        # and the graph's stream is answered: the held stray is refused by it
        for k in range(3):
            reference.publish(joint_state(7 * S + k * MS, position=[0.5]))
            spin_until(
                executor, lambda: node.reference_in.newest_seen == 7 * S + k * MS, 'the reference'
            )
            encoder.publish(joint_state(7 * S + k * MS, position=[0.3]))
            spin_until(executor, lambda: len(commands) == k + 1, 'the answer')
    finally:
        executor.shutdown()
        for n in (node, probe):
            n.destroy_node()


# -- the other nodes ------------------------------------------------------------------------


def _orders(*inputs):
    """Every order of the inputs' stray samples, and each input's alone."""
    return list(itertools.permutations(inputs)) + [(i,) for i in inputs]


@pytest.mark.parametrize('start', list(STARTS), ids=list(STARTS))
def test_the_selector_survives_its_controllers_commands_in_every_order(context, start):
    """Stray commands on either controller's topic before the other's: the selector then
    forwards the active one's commands on the graph's stream, and a swap still works."""
    start_ns = STARTS[start]
    for order in _orders('hinf', 'switched'):
        node = SelectorNode(context=context, parameter_overrides=params(use_sim_time=True))
        try:
            out = node.out = Capture('effort')
            subs = {i.name.rsplit('/', 2)[-2]: i.sub for i in node.inputs}
            feed = Feed()
            for which in order:
                for stamp in STRAY:
                    feed.send(subs[which], joint_bytes(stamp, effort=[0.1]), 'stray')
            first = len(out.out)
            for k in range(LOOP):
                if k == LOOP // 2:
                    (result,) = node.set_parameters(
                        [rclpy.parameter.Parameter('active_controller', value='switched')]
                    )
                    assert result.successful, (order, result.reason)
                for name, tau in (('hinf', 0.2 + 1e-3 * k), ('switched', 0.2 + 2e-3 * k)):
                    feed.send(subs[name], joint_bytes(start_ns + k * MS, effort=[tau]), 'graph')
            forwarded = dict(out.out[first:])
            for k in range(2, LOOP):
                tau = 0.2 + (1e-3 if k < LOOP // 2 else 2e-3) * k
                assert forwarded.get(start_ns + k * MS) == tau, (order, k, forwarded)
        finally:
            node.destroy_node()


@pytest.mark.parametrize('start', list(STARTS), ids=list(STARTS))
def test_the_motor_survives_commands_and_clock_in_every_order(context, start):
    """Stray torque commands before /clock, stray /clock ticks before commands: then the
    motor answers each command of the graph's stream with the torque it gives."""
    start_ns = STARTS[start]
    for order in _orders('command', 'clock'):
        node = MotorNode(context=context, parameter_overrides=params(use_sim_time=True))
        try:
            out = node.applied_pub = Capture('effort')
            subs = {'command': node.command_in.sub, 'clock': node.clock_in.sub}
            feed = Feed()
            for which in order:
                for stamp in STRAY:
                    feed.send(
                        subs[which],
                        joint_bytes(stamp, effort=[0.1])
                        if which == 'command'
                        else clock_bytes(stamp),
                        'stray',
                    )
            first = len(out.out)
            for k in range(LOOP):
                feed.send(subs['clock'], clock_bytes(start_ns + k * MS), 'graph')
                feed.send(subs['command'], joint_bytes(start_ns + k * MS, effort=[0.3]), 'graph')
            applied = dict(out.out[first:])
            expected = node.allocator.allocate(0.3).tau_applied
            for k in range(2, LOOP):
                assert applied.get(start_ns + k * MS) == expected, (order, k, applied)
            assert not node.tripped, order
        finally:
            node.destroy_node()


@pytest.mark.parametrize('start', list(STARTS), ids=list(STARTS))
def test_viz_survives_encoder_and_reference_in_every_order(context, start):
    """Stray encoder or reference samples first: viz then draws the graph's rod."""
    start_ns = STARTS[start]
    for order in _orders('encoder', 'reference'):
        node = VizNode(context=context, parameter_overrides=params(use_sim_time=True))
        try:
            drawn = []
            node.pub = type(
                'Drawn',
                (),
                {
                    'publish': lambda self, a: drawn.append(
                        (
                            a.markers[0].header.stamp.sec * S + a.markers[0].header.stamp.nanosec,
                            a.markers[-1].text,
                        )
                    )
                },
            )()
            subs = {'encoder': node.encoder_in.sub, 'reference': node.reference_in.sub}
            feed = Feed()
            for which in order:
                for stamp in STRAY:
                    feed.send(subs[which], joint_bytes(stamp, position=[0.31]), 'stray')
            first = len(drawn)
            for k in range(100):  # 0.1 s: five arrays at 50 Hz
                feed.send(
                    subs['reference'], joint_bytes(start_ns + k * MS, position=[0.5]), 'graph'
                )
                feed.send(
                    subs['encoder'], joint_bytes(start_ns + k * MS, position=[_theta(k)]), 'graph'
                )
            stamps = [s for s, _ in drawn[first:]]
            # (a stray one may be drawn too: stamped 1 s, at 1 Hz, it is within 20 of its
            # own periods of the graph's t = 0, the tolerance of a stream that slow)
            assert stamps[-4:] == [start_ns + k * 20 * MS for k in range(1, 5)], (order, stamps)
            assert 'r = 0.500' in drawn[-1][1], (order, drawn[-1])
        finally:
            node.destroy_node()


@pytest.mark.parametrize('when', ['before it starts', 'once it runs'])
def test_the_plant_survives_stray_torques_against_its_ownclock_bytes(context, when):
    """Applied torques stamped 5, 6 and 1 s, ahead of a lockstep plant at t = 0, before it
    starts or once it runs: refused, counted, and the plant steps on the motor's real
    answers."""
    from aeropend_plant.nodes.plant_node import PlantNode

    plant = PlantNode(
        context=context,
        parameter_overrides=params(
            use_sim_time=True, mode='lockstep', paused=(when == 'before it starts')
        ),
    )
    probe = rclpy.create_node('probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in (plant, probe):
        executor.add_node(n)
    try:
        probe.create_publisher(JointState, 'applied_torque', CONTROL_QOS)  # a motor is there
        feed = Feed()

        def strays():
            for stamp in STRAY:
                feed.send(plant.torque_in.sub, joint_bytes(stamp, effort=[0.1]), 'stray')

        if when == 'before it starts':
            strays()
            plant.set_parameters([rclpy.parameter.Parameter('paused', value=False)])
        spin_until(executor, lambda: plant.started, 'the plant to start')
        if when == 'once it runs':
            strays()
        assert plant.torque_in.tally['implausible'] == 3  # (ahead of t = 0, either way)
        for k in range(LOOP):
            assert plant.k == k
            feed.send(plant.torque_in.sub, joint_bytes(plant.t_ns, effort=[0.2]), 'graph')
        assert plant.k == LOOP and not plant.stalled
    finally:
        executor.shutdown()
        for n in (plant, probe):
            n.destroy_node()


@pytest.mark.parametrize('first', ['encoder', 'clock'])
def test_the_recorder_keeps_every_message_whichever_comes_first(context, tmp_path, first):
    """Encoder samples before any /clock (held, then logged at the first tick) or stray
    /clock ticks (5, 6, 1 s) before any encoder sample: every message is in the bag, none
    lost, each logged at the newest /clock received before it (the first one for those
    that came before any)."""
    from rosgraph_msgs.msg import Clock as ClockMsg

    from aeropend_msgs_util.bag import BagReader
    from aeropend_msgs_util.nodes.recorder_node import Recorder
    from aeropend_msgs_util.runtime.messages import clock
    from aeropend_msgs_util.runtime.qos import CLOCK_QOS

    probe = rclpy.create_node('probe', context=context)
    encoder = probe.create_publisher(JointState, 'encoder', CONTROL_QOS)
    ticks = probe.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
    rec = Recorder(
        context=context,
        parameter_overrides=params(
            use_sim_time=True, bag_dir=str(tmp_path / 'bag'), topics=['/encoder', '/clock']
        ),
    )
    executor = SingleThreadedExecutor(context=context)
    for n in (rec, probe):
        executor.add_node(n)
    try:
        spin_until(executor, lambda: rec.matched(['/encoder', '/clock']), 'the recorder')

        def publish(pub, msg):  # one at a time: taken (written, or held) before the next
            n = rec.message_count + len(rec._early)
            pub.publish(msg)
            spin_until(
                executor,
                lambda: rec.message_count + len(rec._early) > n,
                'the recorder to take it',
            )

        steps = (
            [('encoder', 5 * S), ('encoder', 6 * S)]
            if first == 'encoder'
            else [('clock', s) for s in STRAY]
        )
        steps += [(kind, 2 * S + k * MS) for k in range(5) for kind in ('clock', 'encoder')]
        newest = None
        expected = []  # (topic, log time)
        for kind, ns in steps:
            if kind == 'clock':
                newest = ns
                publish(ticks, clock(ns))
            else:
                publish(encoder, joint_state(ns, position=[0.3]))
            expected.append((kind, newest))
        first_clock = next(ns for kind, ns in steps if kind == 'clock')
        expected = [(k, first_clock if t is None else t) for k, t in expected]
    finally:
        executor.shutdown()
        rec.destroy_node()
        probe.destroy_node()
    with BagReader(tmp_path / 'bag') as reader:
        got = [(m.topic.lstrip('/'), m.log_time_ns) for m in reader.messages()]
        assert sum(reader.lost_counts().values()) == 0
    assert sorted(got) == sorted(expected)
