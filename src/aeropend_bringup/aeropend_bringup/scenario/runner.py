"""The scenario runner: :func:`run` brings a scenario's graph up and returns its bag.

The graph runs as separate processes or in one process, supervised to its duration.

It ties the other three modules together: :mod:`.model` says what runs, :mod:`.processes`
starts and stops the executables, :mod:`.supervisor` decides when the loop starts and
when it is over. Here live only what one run needs besides them: its ROS context and
executor, the in-process graph, and the live bridge.
"""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

from aeropend_control.nodes import NODES
from aeropend_msgs_util.nodes.bridge_node import BridgeNode
from aeropend_msgs_util.oserrors import os_error_reason
from aeropend_msgs_util.runtime.isolation import isolate_environment
from aeropend_msgs_util.runtime.params import ParameterError

from .claims import RunClaimed, claim_run
from .model import MODES, Scenario, ScenarioError
from .processes import exited, remote_commands, start_processes, stop_processes
from .supervisor import Supervisor


@dataclass(frozen=True)
class Live:
    """Serve a run live over the Foxglove WebSocket protocol.

    The ``bridge`` node is hosted in the runner's own process: with separate processes it
    stays out of the loop's.

    Parameters
    ----------
    host : str
        The address to serve on.
    port : int
        The TCP port; 0 takes a free one.
    wait_for_client : bool
        Start the loop only once the bridge serves every topic of the graph and a client
        has subscribed to the encoder, so that the run is watched from its first step.
    client_publish : bool
        Clients may publish, on ``publish_topics`` only (the bridge's parameters).
    publish_topics : tuple of str
        The topics a client may publish on when ``client_publish`` is on.
    """

    host: str = '127.0.0.1'
    port: int = 8765
    wait_for_client: bool = False
    client_publish: bool = False
    publish_topics: tuple[str, ...] = ('reference',)


def make_nodes_in_process(
    scenario: Scenario, mode: str, bag_dir: Path, context: Context
) -> list[Node]:
    """Build the graph's nodes, recorder included, in this process.

    Parameters
    ----------
    scenario : Scenario
    mode : str
        One of :data:`~.model.MODES`.
    bag_dir : Path
        The recorder's bag folder.
    context : rclpy.context.Context
        The context every node is created in.

    Returns
    -------
    list of rclpy.node.Node
        In the order of ``scenario.graph``, the recorder last.
    """
    nodes = []
    for name in scenario.graph + ['recorder']:
        _, _, module, cls = NODES[name]
        node_cls = getattr(importlib.import_module(module), cls)
        overrides = [
            Parameter(k, value=v) for k, v in scenario.parameters(name, mode, bag_dir).items()
        ]
        nodes.append(
            node_cls(
                context=context,
                namespace=scenario.namespace,
                parameter_overrides=overrides,
                cli_args=['--ros-args'] + scenario.remaps(),
            )
        )
    return nodes


def run(
    scenario: Scenario,
    out_dir: Path,
    *,
    mode: str = 'lockstep',
    in_process: bool = False,
    log: Callable[[str], object] = print,
    timing: dict | None = None,
    live: Live | None = None,
    remote: tuple[str, ...] = (),
) -> Path:
    """Run a scenario through ROS, recorded.

    Parameters
    ----------
    scenario : Scenario
    out_dir : Path
        The run's folder: ``bag/`` (replaced if there is one), ``params.yaml`` and
        ``logs/`` of the executables.
    mode : str
        One of :data:`~.model.MODES`.
    in_process : bool
        Every node in this process and one EventsExecutor, instead of the executables.
    log : callable
        Where the run's lines go.
    timing : dict, optional
        Gets the loop's ``wall_s`` from its first step to its last, and its ``steps``.
    live : Live, optional
        Serve the run over the Foxglove WebSocket protocol while it runs.
    remote : tuple of str
        Nodes of the graph this runner does not start: they run elsewhere (another
        machine on the same ROS domain), each started with the command the runner logs
        (``remote: ...``), and the run waits for them as for its own.

    Returns
    -------
    Path
        The bag folder.

    Raises
    ------
    ScenarioError
        A bad mode or ``remote``, an output folder that cannot be written, or a run that
        did not reach its end (a graph that never came up, a stall, a node that exited).
    """
    if mode not in MODES:
        raise ScenarioError(f'mode must be one of {MODES}, got {mode!r}')
    unknown = [n for n in remote if n not in scenario.graph]
    if unknown or (remote and in_process):
        raise ScenarioError(
            f'--remote names nodes of the graph {scenario.graph} run as '
            f'separate processes, got {list(remote)}'
            f'{" in one process" if in_process else ""}'
        )
    out_dir = Path(out_dir)
    try:  # an output folder that cannot be written fails here, before any ROS graph
        out_dir.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=out_dir).close()
    except OSError as exc:
        raise ScenarioError(
            f'{out_dir}: cannot write the output folder: {os_error_reason(exc)}'
        ) from None
    if remote:  # other hosts: discovery beyond this one (unless the user chose otherwise)
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    domain = isolate_environment()
    try:  # before the old bag is removed: the run that was there first wins (issue 25)
        claims = claim_run(scenario.name, scenario.namespace, domain, out_dir)
    except RunClaimed as exc:
        raise ScenarioError(f'{scenario.name}: not started: {exc}') from None
    try:
        return _run_claimed(scenario, out_dir, domain, mode, in_process, log, timing, live, remote)
    finally:
        claims.release()


def _run_claimed(scenario, out_dir, domain, mode, in_process, log, timing, live, remote) -> Path:
    """:func:`run`, once the output folder and the namespace on the domain are claimed."""
    bag_dir = out_dir / 'bag'
    if bag_dir.exists():
        shutil.rmtree(bag_dir)
    log(f'{scenario.name}: {scenario.description}')
    log(
        f'  {mode}, {"one process" if in_process else "separate processes"}, '
        f'namespace {scenario.namespace}, ROS_DOMAIN_ID={domain}'
    )

    context = Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=None)
    executor = EventsExecutor(context=context)
    nodes: list[Node] = []
    procs: dict[str, subprocess.Popen] = {}
    supervisor_node = rclpy.create_node(
        'scenario_supervisor', namespace=scenario.namespace, context=context
    )
    executor.add_node(supervisor_node)
    t0 = time.monotonic()
    try:
        if in_process:
            # One executor for the whole graph, the recorder included (its raw
            # subscriptions run in the EventsExecutor once their callbacks take message
            # info the way it passes it: aeropend_msgs_util.runtime.inputs.with_message_info).
            nodes = make_nodes_in_process(scenario, mode, bag_dir, context)
            for n in nodes:
                executor.add_node(n)
        else:
            env = (
                f'ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE='
                f'{os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]}'
            )
            start_processes(scenario, mode, bag_dir, out_dir, procs, remote)
            for command in remote_commands(scenario, out_dir, remote):
                log(f'  remote: {env} {command}')
        waiting_for: list[Callable[[], str | None]] = []  # what the start waits for besides
        if live is not None:  # the graph
            bridge = _start_bridge(scenario, live, context)
            nodes.append(bridge)
            executor.add_node(bridge)
            log(
                f'  live: {bridge.url} (Foxglove: Open connection > Foxglove WebSocket)'
                + (
                    '; the run starts once a client subscribes to the encoder'
                    if live.wait_for_client
                    else ''
                )
            )
            if live.wait_for_client:

                def watcher() -> str | None:
                    missing = bridge.not_served(scenario.topics())
                    if missing is not None:
                        return f'the bridge on {missing}'
                    encoder = f'{scenario.namespace}/encoder'
                    return None if bridge.watched(encoder) else f'a client on {encoder}'

                waiting_for.append(watcher)
        supervisor = Supervisor(
            supervisor_node,
            scenario,
            mode,
            match_reports=not in_process,
            hold=lambda: next((m for m in (w() for w in waiting_for) if m), None),
        )
        never = Future()
        while context.ok():
            # 10 ms of events in C++ per turn (spin_once would come back after each one:
            # in one process that cost the loop a tenth of its speed)
            executor.spin_until_future_complete(never, timeout_sec=0.01)
            if supervisor.step():
                break
            # The plant exits by itself once it reached the duration (exit code 0).
            dead = exited(procs, out_dir, plant_done=supervisor.clock_ns >= supervisor.end_ns)
            if dead is not None:
                supervisor.error = dead
                break
        if supervisor.error:
            raise ScenarioError(f'{scenario.name}: {supervisor.error}')
        first, last = supervisor.loop_wall
        steps = scenario.steps
        log(
            f'  ran {scenario.duration:g} s of sim time in {time.monotonic() - t0:.1f} s '
            f'(the loop: {steps} steps in {last - first:.1f} s, '
            f'{steps / max(last - first, 1e-9):.0f} steps/s)'
        )
        if timing is not None:
            timing.update(wall_s=last - first, steps=steps)
        if remote:
            log(f'  the run is over: stop {", ".join(remote)} where they run (Ctrl-C)')
    finally:
        for n in nodes:
            finish = getattr(n, 'finish', None)
            if finish is not None and context.ok():
                finish(executor)  # the recorder drains its queue and closes its bag
        for n in nodes:
            n.destroy_node()
        stop_processes(procs, out_dir)
        supervisor_node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    return bag_dir


def _start_bridge(scenario: Scenario, live: Live, context: Context) -> BridgeNode:
    try:
        return BridgeNode(
            context=context,
            namespace=scenario.namespace,
            parameter_overrides=[
                Parameter('use_sim_time', value=True),
                Parameter('host', value=live.host),
                Parameter('port', value=int(live.port)),
                Parameter('client_publish', value=live.client_publish),
                Parameter('publish_topics', value=list(live.publish_topics)),
            ],
            cli_args=['--ros-args'] + scenario.remaps(),
        )
    except ParameterError as exc:
        raise ScenarioError(f'--live: {exc}') from None
