r"""graph: several aeropend nodes in one process and one executor, as a component container.

::

    ros2 run aeropend_control graph --ros-args -p use_sim_time:=true \
        -p nodes:="[plant, motor, reference, hinf, recorder]" -p bag_dir:=my_bag

Each hosted node is the same class as its own executable, with the same name, topics and
parameters: a ``-p`` applies to every node that has that parameter (``rate_hz`` to the
plant and the controllers, ``design`` to hinf), and a ``--params-file`` section named
after a node (``/plant:``) to that node alone. In one process the loop is a chain of
calls in one executor, which is how a small machine keeps 1 kHz (see
docs/notes/nodes.md); the separate executables stay.
"""

from __future__ import annotations

import importlib

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from aeropend_msgs_util.runtime.inputs import follow_sim_time
from aeropend_msgs_util.runtime.params import ParameterError
from aeropend_msgs_util.runtime.spin import run_nodes

from . import NODES

DEFAULT_NODES = ['plant', 'motor', 'reference', 'hinf', 'recorder']


class GraphNode(Node):
    """The container itself: says which nodes it hosts (``nodes``, read-only).

    It reads no time, so with ``use_sim_time`` it keeps no /clock subscription of its own
    (rclpy's TimeSource would take every tick once more, in the loop's only thread).
    """

    def __init__(self, **kwargs):
        super().__init__('graph', **kwargs)
        follow_sim_time(self)
        names = self.declare_parameter(
            'nodes',
            DEFAULT_NODES,
            ParameterDescriptor(
                description=f'nodes to host, of: {", ".join(NODES)}', read_only=True
            ),
        ).value
        unknown = [n for n in names if n not in NODES]
        if unknown or not names or len(set(names)) != len(names):
            raise ParameterError(
                f"'nodes' must be distinct names of {list(NODES)}, got {list(names)}"
            )
        self.hosted = list(names)


def make_nodes():
    """Yield the container, then each hosted node.

    One by one, so that a node that cannot start leaves the ones before it to be destroyed.
    """
    container = GraphNode()
    yield container
    for name in container.hosted:
        module, cls = NODES[name][2:]
        yield getattr(importlib.import_module(module), cls)()
    container.get_logger().info(f'hosting {", ".join(container.hosted)} in one executor')


def main(args=None):
    """Run the container and its hosted nodes until shutdown."""
    return run_nodes(make_nodes, args, name='graph')


if __name__ == '__main__':
    main()
