"""reference: publishes the reference angle on every /clock tick, stamped with that tick.

One sample per tick, stamped like the encoder sample of that instant, lets a controller
pair encoder and reference by stamp: lockstep runs stay deterministic however the two
messages race. Default profile: the π step at t = 1 s of Breganon 2021 Sec. 4.

Ticks are admitted from one /clock writer (a second /clock publisher is refused and
said); the node's sim time follows them.

The profile (``times``, ``values``, ``initial``, ``ramp_time``) can change at runtime;
``times`` and ``values`` must keep equal lengths, so change them together
(set_parameters_atomically, or a params file). NaN or out-of-range values are refused.
"""

from __future__ import annotations

import math

from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from aeropend_msgs_util.plausible import clock_sample
from aeropend_msgs_util.runtime.inputs import GuardedInput, follow_sim_time
from aeropend_msgs_util.runtime.messages import NS_PER_S, JointSample
from aeropend_msgs_util.runtime.params import Spec, ValidatedParameters
from aeropend_msgs_util.runtime.qos import CLOCK_QOS, CONTROL_QOS
from aeropend_msgs_util.runtime.spin import node_main
from aeropend_msgs_util.runtime.status import Diagnostics

from ..reference import ReferenceError, make_profile


class ReferenceNode(ValidatedParameters, Node):
    """The reference node: one reference sample per /clock tick, stamped with the tick."""

    def __init__(self, **kwargs):
        super().__init__('reference', **kwargs)
        self.declare_validated(
            [
                Spec('times', [1.0], 'instants of the reference changes [s]'),
                Spec('values', [math.pi], 'reference from each instant on [rad]'),
                Spec('initial', 0.0, 'reference before the first instant [rad]'),
                Spec(
                    'ramp_time',
                    0.0,
                    'length of a linear ramp at each change [s]; 0 = steps',
                    min=0.0,
                    max=1e4,
                ),
                Spec('min_value', -math.pi, 'lowest accepted reference [rad]'),
                Spec('max_value', math.pi, 'highest accepted reference [rad]'),
            ]
        )
        self.profile = self._profile(self.parameter_values())
        self.pub = self.create_publisher(JointState, 'reference', CONTROL_QOS)
        self._msg = JointSample()
        self.set_sim_time = follow_sim_time(self)
        # Every tick of the one /clock writer is answered, wherever time goes: the
        # controller judges the reference stream itself.
        self.clock_in = GuardedInput(
            self,
            ClockMsg,
            '/clock',
            CLOCK_QOS,
            read=clock_sample,
            on_sample=self._on_tick,
            ordered=False,
        )
        self.diagnostics = Diagnostics(self, self.clock_in.counters)
        self.published = 0
        # (a by-hand user sees what it will publish, and then that it does)
        self.get_logger().info(
            f'publishing {self.profile.describe()} on {self.pub.topic_name}, one sample '
            f'per {self.clock_in.sub.topic_name} tick: waiting for the first tick'
        )

    @staticmethod
    def _profile(v):
        return make_profile(
            v['times'],
            v['values'],
            v['initial'],
            ramp_time=v['ramp_time'],
            min_value=v['min_value'],
            max_value=v['max_value'],
        )

    def validate(self, values):
        """Refuse a profile that ``make_profile`` refuses, with its reason."""
        try:
            self._profile(values)
        except ReferenceError as exc:
            return str(exc)
        return None

    def on_change(self, changed):
        """Rebuild the profile from the accepted parameters and log it."""
        self.profile = self._profile(self.parameter_values())
        self.get_logger().info(f'new reference profile: {self.profile.describe()}')

    def _on_tick(self, ns: int, _value) -> None:
        self.set_sim_time(ns)
        r = self.profile.value(ns / NS_PER_S)
        self.pub.publish(self._msg.fill(ns, r))
        if not self.published:
            self.get_logger().info(
                f'publishing: first reference at t = {ns / NS_PER_S:g} s, r = {r:g} rad'
            )
        self.published += 1


def main(args=None):
    """Run the reference node until shutdown."""
    return node_main(ReferenceNode, args)


if __name__ == '__main__':
    main()
