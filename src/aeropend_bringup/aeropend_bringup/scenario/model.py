"""The scenario model: what a scenario file says, loaded and checked.

And the parameter file its graph's executables start with.

A scenario names the graph to run (plant, motor, reference, one controller or several
behind a selector, viz), each node's parameters, the run's duration and what to measure.
This module starts nothing (:mod:`.runner` does) and imports no ROS module itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import yaml

from aeropend_control.hinf import DESIGN_NAMES
from aeropend_control.nodes import NODES
from aeropend_plant.rig import load_rig

#: the controllers a scenario can run
CONTROLLERS = ('hinf', 'switched')
#: how the plant is paced: step by step with the controller, or by the wall clock
MODES = ('lockstep', 'realtime')
#: wall seconds a scenario's lockstep plant waits for a torque (above the stall timeout)
LOCKSTEP_TIMEOUT = 60.0


class ScenarioError(RuntimeError):
    """A scenario that cannot be loaded or did not run to its end."""


@dataclass(frozen=True)
class Scenario:
    """One scenario: which graph runs, with which parameters, for how long.

    Parameters
    ----------
    name : str
        The scenario's name; its namespace is ``/<name>`` with ``-`` as ``_``.
    description : str
        One line saying what it shows.
    rig : str
        The rig file every node with a rig loads (``aeropend_plant/rigs/<rig>.yaml``).
    duration : float
        Seconds of sim time.
    controller : str or tuple of str
        One controller, or several behind a selector (a swap).
    nodes : dict
        ``{node: {parameter: value}}``, flat ``a.b`` names.
    metrics : dict
        How :func:`aeropend_bringup.bagtools.analysis.bag_metrics` reads the bag.
    paper : dict
        The paper's figures the metrics are compared with.
    viz : bool
        Run the viz node (and so record its markers).
    """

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
        """The run's namespace: ``/<name>``, ``-`` written ``_``."""
        return '/' + self.name.replace('-', '_')

    @property
    def controllers(self) -> list[str]:
        """The controllers of the run, the first one active at the start."""
        return [self.controller] if isinstance(self.controller, str) else list(self.controller)

    @property
    def swap(self) -> bool:
        """Whether the run swaps controllers (a selector between them)."""
        return len(self.controllers) > 1

    @property
    def graph(self) -> list[str]:
        """The nodes of the graph, the recorder aside."""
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
        """The run's /clock, remapped into its namespace.

        Two runs on one domain must not share a clock.
        """
        return f'{self.namespace}/clock'

    def remaps(self) -> list[str]:
        """Return the ``--ros-args`` remapping rules every node of the run gets."""
        return ['-r', f'/clock:={self.clock_topic}']

    def parameters(self, node: str, mode: str, bag_dir: Path | None = None) -> dict[str, Any]:
        """Parameters of one node of this scenario's graph.

        Parameters
        ----------
        node : str
            A name of :data:`aeropend_control.nodes.NODES`.
        mode : str
            One of :data:`MODES`.
        bag_dir : Path, optional
            The recorder's bag folder.

        Returns
        -------
        dict
            ``{name: value}`` with flat ``a.b`` names.
        """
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
                # a bag that ends before this says so (aeropend_msgs_util.bag.integrity)
                f'planned_duration_s={float(self.duration)!r}',
            ]
        return params

    def mismatch(self) -> str:
        """Say what the rig does that the controllers do not know of, in one line ('none').

        Plant rig values other than the controllers', a torque disturbance, encoder
        quantization and noise, motor gain errors.
        """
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
        """Whether the scenario's rig has a motor voltage model (so motor voltages)."""
        return load_rig(self.rig).has_voltage_model


def scenario_files() -> dict[str, Traversable]:
    """Return the scenario files this package installs.

    Returns
    -------
    dict
        ``{name: file}``, the name being the file's without ``.yaml``.
    """
    folder = resources.files('aeropend_bringup') / 'scenarios'
    return {p.name[:-5]: p for p in folder.iterdir() if p.name.endswith('.yaml')}


def scenario_names() -> list[str]:
    """Return the names of the installed scenarios, sorted."""
    return sorted(scenario_files())


def load_scenario(name_or_path: str) -> Scenario:
    """Load a scenario, checked, by its name or from a YAML file.

    Parameters
    ----------
    name_or_path : str
        An installed scenario's name (:func:`scenario_names`) or a file's path.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        An unknown name or missing file, invalid YAML, a missing key, a duration that is
        not a positive number, an unknown controller or node, a ``viz`` that is not a
        boolean.
    """
    files = scenario_files()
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
    """Return the scenario run by another controller.

    The plant, motor and reference stay, so a comparison needs no extra files. On a rig
    without an operating point of its own (breganon2021) the switched design is
    linearized at the scenario's last reference, where the rod is asked to end.

    Parameters
    ----------
    scenario : Scenario
        A scenario with one controller.
    choice : str
        ``hinf[:DESIGN]`` (one of ``aeropend_control.hinf.DESIGN_NAMES``, default
        published) or ``switched[:GAINS]`` (designed or published).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        A choice that is neither, or a scenario that swaps controllers.
    """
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
    """Write the ``--params-file`` of a run: every node's parameters under its full name.

    Parameters
    ----------
    scenario : Scenario
    mode : str
        One of :data:`MODES`.
    bag_dir : Path
        The recorder's bag folder.
    path : Path
        The YAML file to write.
    """
    doc = {
        f'{scenario.namespace}/{n}': {
            'ros__parameters': _nested(scenario.parameters(n, mode, bag_dir))
        }
        for n in scenario.graph + ['recorder']
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
