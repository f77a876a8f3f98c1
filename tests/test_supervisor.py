"""The scenario supervisor's discovery: slow start-ups that keep progressing are waited
for, a graph stuck on one missing piece is reported (a fake monotonic clock makes the
timing exact)."""

import types

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from aeropend_bringup import scenario as scenario_module
from aeropend_bringup.scenario import Supervisor, load_scenario
from aeropend_plant.plant_node import PlantNode


def test_discovery_waits_while_the_graph_grows_and_fails_when_it_stops(context, monkeypatch):
    now = [0.0]
    monkeypatch.setattr(scenario_module, 'time', types.SimpleNamespace(monotonic=lambda: now[0]))
    sc = load_scenario('breganon-pi-step')
    node = rclpy.create_node('supervisor', namespace=sc.namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    plant = None
    try:
        sup = Supervisor(node, sc, 'lockstep', discovery_timeout=10.0)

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
    from aeropend_bringup.scenario import make_nodes_in_process
    from aeropend_msgs_util.matching import MatchReporter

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
