"""Scenarios run through the real ROS graph: one public API over four modules.

- :mod:`.model`: the :class:`Scenario` dataclass, its loader and the parameter file
  (ROS-free);
- :mod:`.processes`: the installed executables, found as ``ros2 run`` finds them,
  started and stopped;
- :mod:`.supervisor`: the :class:`Supervisor` state machine (:class:`SupervisorState`)
  that starts the loop once the graph is up and matched, and ends the run;
- :mod:`.runner`: :func:`run`, separate processes or one process, recorded to a bag.
"""

from .model import (
    CONTROLLERS,
    LOCKSTEP_TIMEOUT,
    MODES,
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_files,
    scenario_names,
    with_controller,
    write_params_file,
)
from .processes import (
    executable,
    exited,
    log_tail,
    remote_commands,
    start_processes,
    stop_processes,
)
from .runner import Live, make_nodes_in_process, run
from .supervisor import Supervisor, SupervisorState

__all__ = [
    'CONTROLLERS',
    'LOCKSTEP_TIMEOUT',
    'MODES',
    'Live',
    'Scenario',
    'ScenarioError',
    'Supervisor',
    'SupervisorState',
    'executable',
    'exited',
    'load_scenario',
    'log_tail',
    'make_nodes_in_process',
    'remote_commands',
    'run',
    'scenario_files',
    'scenario_names',
    'start_processes',
    'stop_processes',
    'with_controller',
    'write_params_file',
]
