"""A deliberately wrong controller, for tests only: the ``hinf`` node with the sign of its
H-infinity controller K flipped (u = -K(z) e: positive feedback around the rod), so that
a test can show that the by-hand check fails a wrong loop, on a quiet machine and on a
loaded one alike, rather than calling it a slow machine.

It is not installed and no parameter turns it on: ``ByHandGraph(programs={'hinf':
[sys.executable, 'tests/wrong_hinf.py']})`` starts it in place of the ``hinf``
executable, with the same node name, parameters and topics."""

from aeropend_control import hinf
from aeropend_control.nodes.hinf_node import HinfNode
from aeropend_msgs_util.runtime.spin import node_main


class FlippedHinfNode(HinfNode):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        a, b, c, d = hinf.discretize(
            self.design, self.dt, self.get_parameter('discretization').value
        )
        self.controller.K = hinf.DiscreteController(a, b, -c, -d)
        self.get_logger().warning('TEST ONLY: the sign of K is flipped')


if __name__ == '__main__':
    node_main(FlippedHinfNode)
