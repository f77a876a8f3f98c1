"""The ROS nodes of aeropend_control, each a thin wrapper of the ROS-free math one level up.

One class per node, its own executable, ``ros2 run aeropend_control <name>``:

- :mod:`.controller_node`: what both controllers share (inputs, lockstep and realtime
  timing, bumpless transfer, anti-windup, watchdogs, diagnostics);
- :mod:`.hinf_node` (``hinf``), :mod:`.switched_node` (``switched``): the two designs;
- :mod:`.reference_node` (``reference``), :mod:`.selector_node` (``selector``: the runtime
  swap), :mod:`.graph_node` (``graph``: chosen nodes in one process).

:data:`NODES` names every node of the graph, of all three packages.
"""

#: every node of the graph: name -> (package, executable, module, class)
NODES = {
    'plant': ('aeropend_plant', 'plant', 'aeropend_plant.nodes.plant_node', 'PlantNode'),
    'motor': ('aeropend_plant', 'motor', 'aeropend_plant.nodes.motor_node', 'MotorNode'),
    'reference': (
        'aeropend_control',
        'reference',
        'aeropend_control.nodes.reference_node',
        'ReferenceNode',
    ),
    'hinf': ('aeropend_control', 'hinf', 'aeropend_control.nodes.hinf_node', 'HinfNode'),
    'switched': (
        'aeropend_control',
        'switched',
        'aeropend_control.nodes.switched_node',
        'SwitchedNode',
    ),
    'selector': (
        'aeropend_control',
        'selector',
        'aeropend_control.nodes.selector_node',
        'SelectorNode',
    ),
    'viz': ('aeropend_plant', 'viz', 'aeropend_plant.nodes.viz_node', 'VizNode'),
    'recorder': (
        'aeropend_msgs_util',
        'recorder',
        'aeropend_msgs_util.nodes.recorder_node',
        'Recorder',
    ),
}
