"""The executables of this package (see ``aeropend_msgs_util.entry``: Ctrl-C during their
imports stops them in one line)."""

from aeropend_msgs_util.entry import main_of

plant = main_of('aeropend_plant.plant_node')
motor = main_of('aeropend_plant.motor_node')
viz = main_of('aeropend_plant.viz_node')
