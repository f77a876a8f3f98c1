"""Scenarios: data files that say which graph to run, with which parameters, for how long.

A scenario runs through the real ROS graph, in a namespace of its own, recorded to a
rosbag2-layout MCAP bag:

- as separate processes (the executables colcon installed, the default), or
- in one process (``in_process=True``): the same node classes in one EventsExecutor.

Every graph has a ``viz`` node (``viz: false`` in the file, or ``--no-viz``, leaves it
out), so every bag holds the rig's markers and plays back as an animation.

Either way a supervisor node waits until every node is up and the recorder subscribes to
every topic, unpauses the plant, follows /clock to the scenario's duration, lets the
recorder drain, and stops the graph (SIGINT, so the recorder finalizes its bag).
"""

from __future__ import annotations

import json
import math
import os
import shlex
import signal
import subprocess
import time
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from aeropend_msgs_util.isolation import isolate_environment

from ..nodes import NODES

CONTROLLERS = ('hinf', 'switched')
MODES = ('lockstep', 'realtime')


class ScenarioError(RuntimeError):
    """A scenario that cannot be loaded or did not run to its end."""


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    rig: str
    duration: float
    controller: str | tuple[str, ...]  # one controller, or several behind a selector
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    paper: dict[str, Any] = field(default_factory=dict)
    viz: bool = True  # run the viz node (and so record its markers)

    @property
    def namespace(self) -> str:
        return '/' + self.name.replace('-', '_')

    @property
    def controllers(self) -> list[str]:
        return [self.controller] if isinstance(self.controller, str) else list(self.controller)

    @property
    def swap(self) -> bool:
        return len(self.controllers) > 1

    @property
    def graph(self) -> list[str]:
        return (
            ['plant', 'motor', 'reference']
            + self.controllers
            + (['selector'] if self.swap else [])
            + (['viz'] if self.viz else [])
        )

    @property
    def steps(self) -> int:
        """Plant steps of a run (at the plant's rate)."""
        rate = float(self.nodes.get('plant', {}).get('rate_hz', 1000.0))
        return int(round(self.duration * rate))

    @property
    def clock_topic(self) -> str:
        """The run's /clock, remapped into its namespace: two runs on one domain must not
        share a clock."""
        return f'{self.namespace}/clock'

    def remaps(self) -> list[str]:
        """The ``--ros-args`` remapping rules every node of the run gets."""
        return ['-r', f'/clock:={self.clock_topic}']

    def parameters(self, node: str, mode: str, bag_dir: Path | None = None) -> dict[str, Any]:
        """Parameters of one node of this scenario's graph (flat ``a.b`` names)."""
        params: dict[str, Any] = {'use_sim_time': True}
        if node not in ('recorder', 'reference'):  # the nodes with a rig
            params['rig.name'] = self.rig
        params.update(self.nodes.get(node, {}))
        if node in ('plant',) + CONTROLLERS:
            params['mode'] = mode
        if node == 'plant':
            params.update(duration=self.duration, paused=True)
            # A loaded machine may hold a process for over a second; stepping on zero
            # torque then would silently change the run. Above the supervisor's stall
            # timeout, a dead node is reported as an error before that can happen.
            params.setdefault('lockstep_timeout', LOCKSTEP_TIMEOUT)
        if self.swap and node in self.controllers:
            params['output_topic'] = f'{node}/torque_command'
        if node == 'selector':
            params['controllers'] = self.controllers
            params.setdefault('active_controller', self.controllers[0])
        if node == 'recorder':
            params['bag_dir'] = str(bag_dir)
            params['custom_data'] = [
                f'scenario={self.name}',
                f'rig={self.rig}',
                f'controller={",".join(self.controllers)}',
                f'mode={mode}',
                'open_loop=false',
                f'mismatch={self.mismatch()}',
            ]
        return params

    def mismatch(self) -> str:
        """What the rig does that the controllers do not know of, in one line ('none'):
        plant rig values other than the controllers', a torque disturbance, encoder
        quantization and noise, motor gain errors."""
        plant, motor = self.nodes.get('plant', {}), self.nodes.get('motor', {})
        parts = []
        for key, value in sorted(plant.items()):
            if key.startswith('rig.'):
                known = {
                    self.nodes.get(c, {}).get(key, "the rig file's") for c in self.controllers
                }
                parts.append(
                    f'plant {key[4:]} = {value:g} (controllers: '
                    f'{", ".join(str(k) for k in sorted(known, key=str))})'
                )
        values = plant.get('disturbance_values', [0.0])
        if any(values):
            parts.append(
                f'torque disturbance {list(values)} N m from t = '
                f'{list(plant.get("disturbance_times", [0.0]))} s'
            )
        if plant.get('encoder_counts'):
            parts.append(f'encoder {plant["encoder_counts"]} counts/rev')
        if plant.get('noise_std'):
            parts.append(f'encoder noise {plant["noise_std"]:g} rad')
        if list(motor.get('gains', [1.0, 1.0])) != [1.0, 1.0]:
            parts.append(f'motor gains {list(motor["gains"])}')
        return '; '.join(parts) or 'none'

    def topics(self) -> list[str]:
        """Absolute names of the topics this graph publishes (all of them are recorded)."""
        names = ['encoder', 'reference', 'torque_command', 'applied_torque']
        if (
            self.nodes.get('motor', {}).get('allocation', 'differential') != 'passthrough'
            and self.rig_has_voltages()
        ):
            names.append('motor_voltages')
        if 'switched' in self.controllers:
            names.append('switching_index')
        if self.swap:
            names += [f'{c}/torque_command' for c in self.controllers] + ['active_controller']
        if self.viz:
            names.append('markers')
        return [f'{self.namespace}/{n}' for n in names] + [self.clock_topic]

    def rig_has_voltages(self) -> bool:
        from aeropend_plant.rig import load_rig

        return load_rig(self.rig).has_voltage_model


def _scenario_files() -> dict[str, Any]:
    folder = resources.files('aeropend_control') / 'scenarios'
    return {p.name[:-5]: p for p in folder.iterdir() if p.name.endswith('.yaml')}


def scenario_names() -> list[str]:
    return sorted(_scenario_files())


def load_scenario(name_or_path: str) -> Scenario:
    files = _scenario_files()
    if name_or_path in files:
        source, text = name_or_path, files[name_or_path].read_text()
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ScenarioError(f"unknown scenario '{name_or_path}'; known: {sorted(files)}")
        source, text = str(path), path.read_text()
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{source}: not valid YAML: {exc}') from None
    if not isinstance(doc, dict):
        raise ScenarioError(f'{source}: a scenario is a mapping')
    missing = {'name', 'rig', 'duration', 'controller'} - set(doc)
    if missing:
        raise ScenarioError(f'{source}: missing {sorted(missing)}')
    duration = doc['duration']
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not math.isfinite(duration)
        or duration <= 0
    ):
        raise ScenarioError(f'{source}: duration must be a positive number, got {duration!r}')
    controller = doc['controller']
    if isinstance(controller, list):
        controller = tuple(controller)
    names = [controller] if isinstance(controller, str) else list(controller)
    if not names or any(c not in CONTROLLERS for c in names) or len(set(names)) != len(names):
        raise ScenarioError(
            f'{source}: controller must be one of {CONTROLLERS} or a list '
            f'of distinct ones, got {doc["controller"]!r}'
        )
    nodes = doc.get('nodes') or {}
    unknown = set(nodes) - set(NODES)
    if unknown:
        raise ScenarioError(f'{source}: unknown nodes {sorted(unknown)}')
    viz = doc.get('viz', True)
    if not isinstance(viz, bool):
        raise ScenarioError(f'{source}: viz must be true or false, got {viz!r}')
    return Scenario(
        name=str(doc['name']),
        description=str(doc.get('description', '')),
        rig=str(doc['rig']),
        duration=float(duration),
        controller=controller,
        nodes={k: dict(v or {}) for k, v in nodes.items()},
        metrics=dict(doc.get('metrics') or {}),
        paper=dict(doc.get('paper') or {}),
        viz=viz,
    )


def with_controller(scenario: Scenario, choice: str) -> Scenario:
    """The scenario run by another controller: ``hinf[:DESIGN]`` (one of
    ``hinf.DESIGN_NAMES``, default published) or ``switched[:GAINS]`` (designed or
    published). The plant, motor and reference stay, so a comparison needs no extra
    files. On a rig without an operating point of its own (breganon2021) the switched
    design is linearized at the scenario's last reference, where the rod is asked to end."""
    from ..hinf import DESIGN_NAMES

    kind, _, option = choice.partition(':')
    options = {'hinf': DESIGN_NAMES, 'switched': ('designed', 'published')}
    if kind not in options or (option and option not in options[kind]):
        raise ScenarioError(
            f'--controller must be hinf[:{"|".join(DESIGN_NAMES)}] or '
            f'switched[:designed|published], got {choice!r}'
        )
    if scenario.swap:
        raise ScenarioError(f'{scenario.name} swaps controllers; --controller runs one')
    rate = float(scenario.nodes.get('plant', {}).get('rate_hz', 1000.0))
    nodes = {k: dict(v) for k, v in scenario.nodes.items() if k not in CONTROLLERS}
    if kind == 'hinf':
        nodes['hinf'] = {
            'design': option or 'published',
            'rate_hz': rate,
            'discretization': 'tustin',
        }
    else:
        nodes['switched'] = {'gains': option or 'designed', 'rate_hz': rate}
        from aeropend_plant.rig import load_rig

        if load_rig(scenario.rig).theta0 is None:
            values = nodes.get('reference', {}).get('values') or [math.pi]
            nodes['switched']['theta0'] = float(values[-1])
    return replace(
        scenario,
        controller=kind,
        nodes=nodes,
        description=f'{scenario.description} [--controller {choice}]',
    )


def _nested(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        *parents, leaf = key.split('.')
        d = out
        for p in parents:
            d = d.setdefault(p, {})
        d[leaf] = value
    return out


def write_params_file(scenario: Scenario, mode: str, bag_dir: Path, path: Path) -> None:
    doc = {
        f'{scenario.namespace}/{n}': {
            'ros__parameters': _nested(scenario.parameters(n, mode, bag_dir))
        }
        for n in scenario.graph + ['recorder']
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def executable(package: str, name: str) -> Path:
    """An installed executable: ``<prefix>/lib/<package>/<name>`` as ``ros2 run`` finds it."""
    import importlib

    module = importlib.import_module(package)
    # <prefix>/lib/python3.X/site-packages/<package>/__init__.py -> <prefix>
    prefix = Path(module.__file__).resolve().parents[4]
    candidates = [prefix / 'lib' / package / name]
    for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if entry:
            candidates.append(Path(entry) / 'lib' / package / name)
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    raise ScenarioError(
        f'executable {package}/{name} not found (looked in '
        f'{[str(c) for c in candidates]}); build the workspace: make setup'
    )


#: wall seconds a scenario's lockstep plant waits for a torque (above the stall timeout)
LOCKSTEP_TIMEOUT = 60.0


@dataclass(frozen=True)
class Live:
    """Serve the run live over the Foxglove WebSocket protocol (the ``bridge`` node, hosted
    in the runner's own process: with separate processes it stays out of the loop's).
    ``port`` 0 takes a free one. ``wait_for_client``: the loop starts only once the bridge
    serves every topic of the graph and a client has subscribed to the encoder, so the
    run is watched from its first step."""

    host: str = '127.0.0.1'
    port: int = 8765
    wait_for_client: bool = False


class Supervisor:
    """Drives a scenario's graph from a node of its own; used by both run modes."""

    def __init__(
        self,
        node,
        scenario: Scenario,
        mode: str,
        *,
        discovery_timeout=60.0,
        stall_timeout=30.0,
        drain_time=1.0,
        match_reports=True,
        hold=lambda: None,
    ):
        """``match_reports``: the graph runs as executables, each reporting what its
        endpoints matched (``aeropend_msgs_util.matching``); the loop starts only once
        every endpoint the graph shows is matched. In one process matching is
        synchronous: without reports a short settle suffices. ``hold()``: what the start
        still waits for besides the graph (a live client), or None."""
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.qos import ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from aeropend_msgs_util.matching import MATCHED_TOPIC, compatible
        from aeropend_msgs_util.qos import LATCHED_QOS

        from aeropend_msgs_util.cdr import PIVOT, decode_clock, joint_value
        from aeropend_msgs_util.qos import CLOCK_QOS, CONTROL_QOS

        self.node, self.scenario, self.mode = node, scenario, mode
        self.hold = hold
        self.Parameter = Parameter
        self.RELIABLE = ReliabilityPolicy.RELIABLE
        self.compatible = compatible
        self.members = scenario.graph + ['recorder']
        self.reports: dict[str, dict] | None = {} if match_reports else None
        if match_reports:
            for name in self.members:
                node.create_subscription(
                    String,
                    f'{scenario.namespace}/{name}/{MATCHED_TOPIC}',
                    lambda msg, n=name: self.reports.__setitem__(n, json.loads(msg.data)),
                    LATCHED_QOS,
                )
        self.params = AsyncParameterClient(node, f'{scenario.namespace}/plant')
        self.clock_ns = -1
        self.end_ns = int(round(scenario.duration * 1e9))
        self.discovery_timeout, self.stall_timeout = discovery_timeout, stall_timeout
        self.drain_time = drain_time
        self.state = 'discovering'
        self.t_state = time.monotonic()
        self.missing: str | None = ''
        self.t_discovered = self.t_state  # when the missing piece last changed
        self.t_progress = time.monotonic()
        self.unpause_future = None
        self.error: str | None = None
        self.t_checked = 0.0

        # wall times of the first and the last step of the loop (its speed, start-up and
        # analysis excluded: aeropend bench)
        self.loop_wall: list[float | None] = [None, None]

        def on_clock(data):
            self.clock_ns = decode_clock(data)
            self.t_progress = time.monotonic()
            if self.loop_wall[0] is None:
                self.loop_wall[0] = self.t_progress
            if self.clock_ns >= self.end_ns and self.loop_wall[1] is None:
                self.loop_wall[1] = self.t_progress

        node.create_subscription(Clock, scenario.clock_topic, on_clock, CLOCK_QOS, raw=True)

        # The last message of a step is the motor's answer: the run is over only once the
        # one for the final step has gone out (then the recorder gets a moment more).
        self.applied_ns = -1

        # (raw: the supervisor must not slow the loop it watches)
        def on_applied(data):
            self.applied_ns = max(self.applied_ns, joint_value(data, PIVOT, 'effort')[0])

        node.create_subscription(JointState, 'applied_torque', on_applied, CONTROL_QOS, raw=True)

    def _intruder(self) -> str | None:
        """A node or publisher on this run's names that is not this run's: another run of
        the same scenario on this domain, a stray ``ros2 topic pub``. It would silently
        mix its samples into this run; the run stops instead."""
        ns = self.scenario.namespace
        names = [(n, s) for n, s in self.node.get_node_names_and_namespaces() if s == ns]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            return (
                f'two nodes named {ns}/{twice[0][0]} on ROS_DOMAIN_ID '
                f'{os.environ.get("ROS_DOMAIN_ID", "0")}: another run of '
                f'{self.scenario.name} shares this domain (run one at a time, or give '
                f'each its own ROS_DOMAIN_ID)'
            )
        members = set(self.members) | {self.node.get_name()}
        for topic in self.scenario.topics():
            for info in self.node.get_publishers_info_by_topic(topic):
                if info.node_name == '_NODE_NAME_UNKNOWN_':
                    continue  # a participant whose node names are not discovered yet
                if info.node_namespace != ns or info.node_name not in members:
                    return (
                        f'a foreign publisher on {topic}: node '
                        f'{info.node_namespace.rstrip("/")}/{info.node_name} is not part of '
                        f'this run'
                    )
        return None

    def _graph_ready(self) -> str | None:
        """What is still missing from the graph, or None."""
        ns = self.scenario.namespace
        present = {(n, s) for n, s in self.node.get_node_names_and_namespaces()}
        for name in self.scenario.graph + ['recorder']:
            if (name, ns) not in present:
                return f'node {ns}/{name}'
        for topic in self.scenario.topics():
            if not self.node.get_publishers_info_by_topic(topic):
                return f'a publisher on {topic}'
            subs = self.node.get_subscriptions_info_by_topic(topic)
            # (not rclpy's own best-effort /clock subscription of the sim-time recorder:
            # the recording one is reliable, as the plant publishes /clock)
            if not any(
                s.node_name == 'recorder'
                and s.node_namespace == ns
                and s.qos_profile.reliability == self.RELIABLE
                for s in subs
            ):
                return f'the recorder on {topic}'
        return None

    def _unmatched(self) -> str | None:
        """An endpoint of the graph that has not matched every compatible peer the graph
        shows, from the reports of the nodes themselves; or None."""
        ns = self.scenario.namespace

        def ours(infos):
            return [i for i in infos if i.node_namespace == ns and i.node_name in self.members]

        for topic in self.scenario.topics():
            pubs = ours(self.node.get_publishers_info_by_topic(topic))
            subs = ours(self.node.get_subscriptions_info_by_topic(topic))
            for mine, peers, kind, what in (
                (pubs, subs, 'pub', 'readers'),
                (subs, pubs, 'sub', 'writers'),
            ):
                for e in mine:
                    want = sum(
                        1
                        for p in peers
                        if (
                            self.compatible(e.qos_profile, p.qos_profile)
                            if kind == 'pub'
                            else self.compatible(p.qos_profile, e.qos_profile)
                        )
                    )
                    have = self.reports.get(e.node_name, {}).get(kind, {}).get(topic)
                    if have is None or have < want:
                        return f'{e.node_name} on {topic}: {have or 0} of {want} {what} matched'
        return None

    def step(self) -> bool:
        """Advance the state machine; True once the run is over (see ``error``)."""
        now = time.monotonic()
        waited = now - self.t_state
        if now - self.t_checked > 0.5 and self.state != 'draining':
            self.t_checked = now
            intruder = self._intruder()
            if intruder is not None:
                self.error = intruder
                return True
        if self.state == 'discovering':
            missing = self._graph_ready()
            if missing != self.missing:
                self.missing, self.t_discovered = missing, now
            if missing is None:
                self._enter('settling')
            elif (
                now - self.t_discovered > self.discovery_timeout
                or waited > 5 * self.discovery_timeout
            ):
                # Slow start-ups on a loaded machine keep making progress (another node,
                # another topic): only a graph stuck on the same missing piece fails.
                self.error = f'graph not ready after {waited:.0f} s: no {missing}'
                return True
        elif self.state == 'settling':
            if self.reports is None:
                if waited <= 0.5:  # one process: matching is synchronous; a moment
                    return False
            else:
                # Discovery is not simultaneous across processes: start only once every
                # endpoint has matched its peers, or a lost step-0 sample stalls the loop.
                unmatched = self._unmatched()
                if unmatched is not None:
                    if waited > self.discovery_timeout:
                        self.error = f'graph not matched after {waited:.0f} s: {unmatched}'
                        return True
                    return False
            if not self.params.wait_for_services(timeout_sec=0.0):
                return False
            if self.hold() is not None:  # (a user's client: no timeout)
                return False
            self.unpause_future = self.params.set_parameters(
                [self.Parameter('paused', value=False)]
            )
            self._enter('running')
            self.t_progress = now
        elif self.state == 'running':
            if self.clock_ns >= self.end_ns:
                self._enter('draining')
            elif now - self.t_progress > self.stall_timeout:
                self.error = (
                    f'simulation stalled at t = {max(self.clock_ns, 0) / 1e9:g} s '
                    f'(no /clock for {now - self.t_progress:.0f} s)'
                )
                return True
        elif self.state == 'draining' and (
            (self.applied_ns >= self.end_ns and waited > self.drain_time)
            or waited > self.drain_time + 10.0
        ):
            self._enter('done')
            return True
        return False

    def _enter(self, state: str) -> None:
        self.state, self.t_state = state, time.monotonic()


def _make_nodes_in_process(scenario: Scenario, mode: str, bag_dir: Path, context):
    import importlib

    from rclpy.parameter import Parameter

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
    log=print,
    timing: dict | None = None,
    live: Live | None = None,
    remote: tuple[str, ...] = (),
) -> Path:
    """Run a scenario through ROS; return the bag folder. ``timing``, if given, gets the
    loop's ``wall_s`` from its first step to its last, and its ``steps``. ``live``: serve
    it over the Foxglove WebSocket protocol while it runs. ``remote``: nodes of the graph
    this runner does not start: they run elsewhere (another machine on the same ROS
    domain), each started with the command the runner logs (``remote: ...``), and the
    run waits for them as for its own."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future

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
    import tempfile

    from aeropend_msgs_util.bag import os_error_reason

    try:  # an output folder that cannot be written fails here, before any ROS graph
        out_dir.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=out_dir).close()
    except OSError as exc:
        raise ScenarioError(
            f'{out_dir}: cannot write the output folder: {os_error_reason(exc)}'
        ) from None
    bag_dir = out_dir / 'bag'
    if bag_dir.exists():
        import shutil

        shutil.rmtree(bag_dir)
    if remote:  # other hosts: discovery beyond this one (unless the user chose otherwise)
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    domain = isolate_environment()
    log(f'{scenario.name}: {scenario.description}')
    log(
        f'  {mode}, {"one process" if in_process else "separate processes"}, '
        f'namespace {scenario.namespace}, ROS_DOMAIN_ID={domain}'
    )

    context = Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=None)
    executor = EventsExecutor(context=context)
    nodes, procs = [], {}
    supervisor_node = rclpy.create_node(
        'scenario_supervisor', namespace=scenario.namespace, context=context
    )
    executor.add_node(supervisor_node)
    t0 = time.monotonic()
    try:
        if in_process:
            # One executor for the whole graph, the recorder included (its raw
            # subscriptions run in the EventsExecutor once their callbacks take message
            # info the way it passes it: aeropend_msgs_util.inputs.with_message_info).
            nodes = _make_nodes_in_process(scenario, mode, bag_dir, context)
            for n in nodes:
                executor.add_node(n)
        else:
            env = (
                f'ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE='
                f'{os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]}'
            )
            _spawn(scenario, mode, bag_dir, out_dir, procs, remote)
            for command in remote_commands(scenario, out_dir, remote):
                log(f'  remote: {env} {command}')
        waiting_for: list = []  # what the start waits for besides the graph
        if live is not None:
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
            dead = [
                n
                for n, p in procs.items()
                if p.poll() is not None
                and not (
                    n == 'plant' and p.returncode == 0 and supervisor.clock_ns >= supervisor.end_ns
                )
            ]
            if dead:
                supervisor.error = (
                    f'node {dead[0]} exited with code '
                    f'{procs[dead[0]].returncode}: {_log_tail(out_dir, dead[0])}'
                )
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
        _stop(procs, out_dir)
        supervisor_node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    return bag_dir


def _start_bridge(scenario: Scenario, live: Live, context):
    from rclpy.parameter import Parameter

    from aeropend_msgs_util.bridge_node import BridgeNode
    from aeropend_msgs_util.params import ParameterError

    try:
        return BridgeNode(
            context=context,
            namespace=scenario.namespace,
            parameter_overrides=[
                Parameter('use_sim_time', value=True),
                Parameter('host', value=live.host),
                Parameter('port', value=int(live.port)),
            ],
            cli_args=['--ros-args'] + scenario.remaps(),
        )
    except ParameterError as exc:
        raise ScenarioError(f'--live: {exc}') from None


def _spawn(
    scenario: Scenario,
    mode: str,
    bag_dir: Path,
    out_dir: Path,
    procs: dict,
    remote: tuple[str, ...] = (),
) -> dict:
    """Start the graph's executables into ``procs`` (the caller's, so that a failure
    part-way still leaves every started process to ``_stop``), all but the ``remote``
    ones (:func:`remote_commands` says how to start those)."""
    params_file = out_dir / 'params.yaml'
    write_params_file(scenario, mode, bag_dir, params_file)
    logs = out_dir / 'logs'
    logs.mkdir(exist_ok=True)
    names = [n for n in ['recorder'] + scenario.graph if n not in remote]
    commands = {
        name: _command(scenario, name, params_file) for name in names
    }  # all resolved before anything starts
    for name in names:
        with open(logs / f'{name}.log', 'w') as log:
            procs[name] = subprocess.Popen(
                commands[name], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
            )
    return procs


def _command(scenario: Scenario, name: str, params_file: Path) -> list[str]:
    return [
        str(executable(*NODES[name][:2])),
        '--ros-args',
        '-r',
        f'__ns:={scenario.namespace}',
        *scenario.remaps(),
        '--params-file',
        str(params_file.resolve()),
    ]


def remote_commands(scenario: Scenario, out_dir: Path, remote: tuple[str, ...]) -> list[str]:
    """The command lines that start the ``remote`` nodes of a run in ``out_dir`` (this
    machine's executables; ``ros2 run <package> <name>`` on a full install), with the run's
    parameter file."""
    return [shlex.join(_command(scenario, name, Path(out_dir) / 'params.yaml')) for name in remote]


def _log_tail(out_dir: Path, name: str, lines: int = 5) -> str:
    try:
        return ' | '.join((out_dir / 'logs' / f'{name}.log').read_text().splitlines()[-lines:])
    except OSError:
        return ''


def _stop(procs: dict, out_dir: Path) -> None:
    """SIGINT the graph, the recorder last so that it has everything when it finalizes."""
    order = [n for n in procs if n != 'recorder'] + (['recorder'] if 'recorder' in procs else [])
    for name in order:
        p = procs[name]
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
