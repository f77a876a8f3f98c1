"""The executables of this package (see ``aeropend_msgs_util.entry``: Ctrl-C during their
imports stops them in one line).
"""

from aeropend_msgs_util.entry import main_of

plant = main_of('aeropend_plant.nodes.plant_node')
motor = main_of('aeropend_plant.nodes.motor_node')
viz = main_of('aeropend_plant.nodes.viz_node')
