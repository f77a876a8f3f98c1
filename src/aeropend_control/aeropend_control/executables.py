"""The executables of this package: one ``main`` per node, for ``ros2 run``.

Each is ``aeropend_msgs_util.entry.main_of`` of its node module, so that Ctrl-C during
the node's imports stops it in one line.
"""

from aeropend_msgs_util.entry import main_of

hinf = main_of('aeropend_control.nodes.hinf_node')
switched = main_of('aeropend_control.nodes.switched_node')
selector = main_of('aeropend_control.nodes.selector_node')
reference = main_of('aeropend_control.nodes.reference_node')
graph = main_of('aeropend_control.nodes.graph_node')
