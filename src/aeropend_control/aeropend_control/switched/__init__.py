"""Robust integral switched control via LMIs of Yamanaka et al. (2024), Sec. 2-4.

ROS-free: numpy, and cvxpy (Clarabel, SCS as fallback) for the LMIs.

One concept per module; everything is re-exported here, so
``from aeropend_control.switched import ...`` is the public API:

- :mod:`.polytope`: the integral-augmented linearization at θ0 (eq. 1-6), the 8
  vertices of eq. 7-8 and the paper's readings of them, u0 (eq. 16);
- :mod:`.lmi`: Theorems 1-2 (eq. 10-11): the design, and certificates of given gains;
- :mod:`.published`: the gains of eq. 15, checked, with a P for the law;
- :mod:`.law`: the switching law (Theorem 3, eq. 12-14) and :class:`SwitchedController`;
- :mod:`.run_metrics`: what a closed-loop run shows (segments, σ occupancy, chattering).

The reference of eq. 17 is in ``aeropend_control.reference``, the closed loop that runs
the controller on the nonlinear model in ``aeropend_control.simulation``; both are
re-exported here as well (``reference_eq17``, ``simulate``, ``SimulationResult``).
"""

from ..reference import reference_eq17
from ..simulation.closed_loop import SimulationResult, simulate
from .law import B0, SwitchedController, filtered_derivative, switching_functions, switching_index
from .lmi import (
    RIG_THEOREM2_DEFAULTS,
    DesignError,
    SwitchedDesign,
    certified_decay_rate,
    closed_loop_eigenvalues,
    design_for_rig,
    design_switched,
    fixed_gain_feasible,
    hysteresis_decay_bound,
    spectral_decay_bound,
)
from .polytope import (
    PRINTED_A21,
    PRINTED_A22,
    PRINTED_B2,
    U0_MAX,
    U0_MIN,
    Polytope,
    augmented_matrices,
    explain_printed_vertices,
    polytope_vertices,
    printed_vertices,
    swap_b,
    u0_nominal,
    u0_range,
    unrounded_inertia_from_print,
    vertices_from_intervals,
    vertices_paper_reading,
    vertices_relative,
)
from .published import check_published_gains, published_design, published_gains
from .run_metrics import chattering, segment_metrics, sigma_fractions

__all__ = [
    'DesignError',
    'Polytope',
    'SwitchedDesign',
    'SwitchedController',
    'SimulationResult',
    'PRINTED_A21',
    'PRINTED_A22',
    'PRINTED_B2',
    'U0_MIN',
    'U0_MAX',
    'B0',
    'augmented_matrices',
    'polytope_vertices',
    'vertices_from_intervals',
    'vertices_paper_reading',
    'vertices_relative',
    'printed_vertices',
    'swap_b',
    'unrounded_inertia_from_print',
    'explain_printed_vertices',
    'u0_nominal',
    'u0_range',
    'design_switched',
    'design_for_rig',
    'RIG_THEOREM2_DEFAULTS',
    'closed_loop_eigenvalues',
    'spectral_decay_bound',
    'certified_decay_rate',
    'fixed_gain_feasible',
    'published_gains',
    'published_design',
    'check_published_gains',
    'switching_functions',
    'switching_index',
    'reference_eq17',
    'simulate',
    'segment_metrics',
    'sigma_fractions',
    'chattering',
    'hysteresis_decay_bound',
    'filtered_derivative',
]
