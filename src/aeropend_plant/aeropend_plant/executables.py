"""The executables of this package, as console-script entry points.

Each starts from ``aeropend_msgs_util.entry.main_of``: a Ctrl-C during its imports stops
it in one line.
"""

from aeropend_msgs_util.entry import main_of

plant = main_of('aeropend_plant.nodes.plant_node')
motor = main_of('aeropend_plant.nodes.motor_node')
viz = main_of('aeropend_plant.nodes.viz_node')
