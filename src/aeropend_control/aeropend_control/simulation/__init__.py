"""Closed loops offline (ROS-free).

One case at a time (:mod:`.closed_loop`, the loop every offline path runs) or many cases
at once (:mod:`.batch`, the sweep's engine, held to the one-case loop bit for bit).
"""

from .closed_loop import LinearPlant, SimulationResult, actuator_for, run, simulate

__all__ = ['LinearPlant', 'SimulationResult', 'actuator_for', 'run', 'simulate']
