"""The executables of this package (see ``entry``: Ctrl-C during their imports stops them
in one line).
"""

from .entry import main_of

recorder = main_of('aeropend_msgs_util.nodes.recorder_node')
replay = main_of('aeropend_msgs_util.nodes.replay_node')
bridge = main_of('aeropend_msgs_util.nodes.bridge_node')
