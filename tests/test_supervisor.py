"""The scenario supervisor: its state machine (SupervisorState) step by step on a fake
graph, without an rclpy context; discovery on a real one (slow start-ups that keep
progressing are waited for, a graph stuck on one missing piece is reported); the wait for
every endpoint's match reports. A fake monotonic clock makes the timing exact."""

import json
import types
from dataclasses import replace

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from aeropend_bringup.scenario import (
    Supervisor,
    SupervisorState,
    load_scenario,
    make_nodes_in_process,
)
from aeropend_msgs_util.runtime.matching import MatchReporter
from aeropend_msgs_util.runtime.qos import CONTROL_QOS
from aeropend_plant.nodes.plant_node import PlantNode


def test_discovery_waits_while_the_graph_grows_and_fails_when_it_stops(context):
    now = [0.0]
    sc = load_scenario('breganon-pi-step')
    node = rclpy.create_node('supervisor', namespace=sc.namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    plant = None
    try:
        sup = Supervisor(node, sc, 'lockstep', discovery_timeout=10.0, clock=lambda: now[0])

        def at(t):
            now[0] = t
            executor.spin_once(timeout_sec=0.01)
            return sup.step()

        assert not at(0.0) and sup.missing == f'node {sc.namespace}/plant'
        assert not at(9.0)
        plant = PlantNode(
            context=context,
            namespace=sc.namespace,
            parameter_overrides=[Parameter('paused', value=True)],
        )
        for _ in range(100):  # until the graph shows it
            if not at(15.0) and sup.missing != f'node {sc.namespace}/plant':
                break
        # 15 s after the start, but the graph grew at 15 s: no error yet.
        assert sup.error is None and sup.missing == f'node {sc.namespace}/motor'
        assert not at(24.0)
        assert at(25.5)  # 10 s stuck on the motor
        assert sup.error == f'graph not ready after 26 s: no node {sc.namespace}/motor'
    finally:
        executor.shutdown()
        for n in (plant, node):
            if n is not None:
                n.destroy_node()


def test_the_loop_waits_for_every_endpoint_to_report_its_matches(context, tmp_path):
    # The graph in one process, each node reporting its matches as the executables do;
    # the supervisor reads the reports and names an endpoint that has not matched.
    sc = load_scenario('breganon-pi-step')
    nodes = make_nodes_in_process(sc, 'lockstep', tmp_path / 'bag', context)
    node = rclpy.create_node('supervisor', namespace=sc.namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    for n in nodes + [node]:
        executor.add_node(n)
    try:
        for n in nodes:
            MatchReporter(n)
        sup = Supervisor(node, sc, 'lockstep')
        members = set(sc.graph + ['recorder'])
        for _ in range(2000):
            executor.spin_once(timeout_sec=0.01)
            if (
                sup._graph_ready() is None
                and set(sup.reports) == members
                and sup._unmatched() is None
            ):
                break
        assert sup._unmatched() is None, sup._unmatched()
        # One process matches synchronously, so tamper with the reports to see the check.
        sup.reports['hinf']['sub'][f'{sc.namespace}/reference'] = 0
        assert sup._unmatched() == f'hinf on {sc.namespace}/reference: 0 of 1 writers matched'
        del sup.reports['hinf']
        assert sup._unmatched().startswith('hinf on ')
    finally:
        executor.shutdown()
        for n in nodes + [node]:
            n.destroy_node()


# -- the state machine on a fake graph (no rclpy context, no DDS) -----------------------


class FakeGraph:
    """What the supervisor asks of its node: the graph it shows, and the subscriptions
    it creates (their callbacks, to feed them by hand)."""

    def __init__(self, scenario):
        self.ns = scenario.namespace
        self.nodes: list[tuple[str, str]] = []
        self.publishers: dict[str, list] = {}
        self.subscribers: dict[str, list] = {}
        self.callbacks: dict[str, object] = {}

    def create_subscription(self, msg_type, topic, callback, qos, raw=False):
        self.callbacks[topic] = callback

    def get_name(self):
        return 'scenario_supervisor'

    def get_node_names_and_namespaces(self):
        return list(self.nodes)

    def get_publishers_info_by_topic(self, topic):
        return list(self.publishers.get(topic, []))

    def get_subscriptions_info_by_topic(self, topic):
        return list(self.subscribers.get(topic, []))

    def endpoint(self, name, ns=None):
        return types.SimpleNamespace(
            node_name=name, node_namespace=ns or self.ns, qos_profile=CONTROL_QOS
        )

    def bring_up(self, scenario):
        """Every node, a publisher and the recorder on every topic."""
        self.nodes = [(n, self.ns) for n in scenario.graph + ['recorder']]
        for topic in scenario.topics():
            self.publishers[topic] = [self.endpoint('plant')]
            self.subscribers[topic] = [self.endpoint('recorder')]


class FakeParameters:
    def __init__(self):
        self.ready, self.sets = False, []

    def wait_for_services(self, timeout_sec):
        return self.ready

    def set_parameters(self, parameters):
        self.sets.append({p.name: p.value for p in parameters})
        return 'future'


def _clock(t):
    return serialize_message(Clock(clock=rclpy.time.Time(seconds=t).to_msg()))


def _applied(t):
    msg = JointState(name=['pivot'], effort=[0.0])
    msg.header.stamp = rclpy.time.Time(seconds=t).to_msg()
    return serialize_message(msg)


@pytest.fixture
def fake_run():
    sc = replace(load_scenario('breganon-pi-step'), duration=2.0)
    graph, params, now = FakeGraph(sc), FakeParameters(), [0.0]
    sup = Supervisor(
        graph,
        sc,
        'lockstep',
        discovery_timeout=10.0,
        stall_timeout=5.0,
        drain_time=1.0,
        clock=lambda: now[0],
        plant_parameters=params,
    )

    def at(t):
        now[0] = t
        return sup.step()

    return types.SimpleNamespace(sc=sc, graph=graph, params=params, sup=sup, at=at)


def _report_all_matched(run):
    """Each node's report: every endpoint it has matched all its peers."""
    for name in run.sc.graph + ['recorder']:
        topics = run.sc.topics()
        mine = {
            'pub': {t: 1 for t in topics if name == 'plant'},
            'sub': {t: 1 for t in topics if name == 'recorder'},
        }
        run.graph.callbacks[f'{run.sc.namespace}/{name}/_matched'](
            types.SimpleNamespace(data=json.dumps(mine))
        )


def test_a_run_goes_through_every_state_in_order(fake_run):
    run, sc = fake_run, fake_run.sc
    states = [run.sup.state]
    assert run.sup.state is SupervisorState.DISCOVERING
    assert not run.at(0.1) and run.sup.missing == f'node {sc.namespace}/plant'
    run.graph.bring_up(sc)
    assert not run.at(0.2)
    states.append(run.sup.state)
    assert run.sup.state is SupervisorState.SETTLING
    # no reports yet: the first endpoint that has not matched is named, the loop waits
    assert not run.at(0.3) and run.sup.state is SupervisorState.SETTLING
    assert run.sup._unmatched().startswith('plant on ')
    _report_all_matched(run)
    assert not run.at(0.4) and run.sup.state is SupervisorState.SETTLING  # no service yet
    assert run.params.sets == []
    run.params.ready = True
    assert not run.at(0.5)
    states.append(run.sup.state)
    assert run.sup.state is SupervisorState.RUNNING
    assert run.params.sets == [{'paused': False}]  # the plant is unpaused, once
    clock = run.graph.callbacks[sc.clock_topic]
    clock(_clock(1.0))
    assert not run.at(3.0) and run.sup.state is SupervisorState.RUNNING
    clock(_clock(2.0))  # the duration
    assert not run.at(4.0)
    states.append(run.sup.state)
    assert run.sup.state is SupervisorState.DRAINING
    # the motor's answer to the last step has not gone out: the recorder waits for it
    assert not run.at(5.5)
    run.graph.callbacks['applied_torque'](_applied(2.0))
    assert run.at(5.5)
    states.append(run.sup.state)
    assert states == list(SupervisorState)
    assert run.sup.error is None
    assert run.params.sets == [{'paused': False}]


def test_draining_ends_without_the_last_answer_after_ten_seconds_more(fake_run):
    run = fake_run
    run.graph.bring_up(run.sc)
    _report_all_matched(run)
    run.params.ready = True
    run.at(0.0), run.at(0.0)
    assert run.sup.state is SupervisorState.RUNNING
    run.graph.callbacks[run.sc.clock_topic](_clock(2.0))
    run.at(1.0)
    assert run.sup.state is SupervisorState.DRAINING
    assert not run.at(11.9)
    assert run.at(12.1) and run.sup.state is SupervisorState.DONE and run.sup.error is None


def test_a_clock_that_stops_is_a_stall(fake_run):
    run = fake_run
    run.graph.bring_up(run.sc)
    _report_all_matched(run)
    run.params.ready = True
    run.at(0.0), run.at(0.0)
    run.graph.callbacks[run.sc.clock_topic](_clock(0.5))  # at wall 0.0
    assert not run.at(4.9)
    assert run.at(5.1)
    assert run.sup.state is SupervisorState.RUNNING
    assert run.sup.error == 'simulation stalled at t = 0.5 s (no /clock for 5 s)'


def test_a_graph_that_never_matches_fails(fake_run):
    run = fake_run
    run.graph.bring_up(run.sc)
    run.at(0.0)
    assert run.sup.state is SupervisorState.SETTLING
    assert not run.at(10.0)
    assert run.at(10.1)
    assert run.sup.error.startswith('graph not matched after 10 s: plant on ')


def test_a_foreign_publisher_stops_the_run(fake_run):
    run, sc = fake_run, fake_run.sc
    run.graph.bring_up(sc)
    run.graph.publishers[f'{sc.namespace}/reference'].append(
        run.graph.endpoint('talker', ns='/elsewhere')
    )
    assert run.at(1.0)
    assert run.sup.error == (
        f'a foreign publisher on {sc.namespace}/reference: node /elsewhere/talker is not '
        f'part of this run'
    )
