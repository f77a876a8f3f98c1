"""The executables of this package, as console-script entry points.

Each starts from ``entry.main_of``: a Ctrl-C during its imports stops it in one line.
"""

from .entry import main_of

recorder = main_of('aeropend_msgs_util.nodes.recorder_node')
replay = main_of('aeropend_msgs_util.nodes.replay_node')
bridge = main_of('aeropend_msgs_util.nodes.bridge_node')
