"""viz: draws the rig as a ``visualization_msgs/MarkerArray`` on ``markers``.

For Foxglove's 3-D panel and RViz (fixed frame ``world``).

The parts come from ``drawing.RigDrawing``: stand, pivot, the rod at the encoder angle,
the rig's own parts (two propellers for breganon2021; propeller and counterweight for
yamanaka2024), a thrust arrow per propeller (its length from the motor's voltage, or from
the applied torque on a rig without a voltage model), a translucent ghost rod at the
reference, and a label with t, θ and r.

One array per ``1/rate_hz`` of sim time (default 50 Hz: a bag stays small and a 3-D
panel needs no more), drawn at the first encoder sample of each period and stamped with
that sample's stamp: the rod in an array is the encoder angle of its stamp, exactly.
Reference, voltages and torque are the newest received by then (in lockstep the answers
to the drawn sample come after it: the arrows show the torque of the sample before).

Time jumps follow the controllers' policy (``inputs.GuardedInput``): encoder and
reference corroborate each other's jumps; on a confirmed new timeline (a restarted
plant) the node starts drawing afresh. The rod is drawn at the encoder's multi-turn
angle as it reads (a rod that spun reads many turns, ``plausible.ENCODER_LIMIT``; the
drawing is the same place of the rod, and the label says the count); a reference
beyond two turns is no setpoint (as in the controllers). Samples that are not the
pivot's, not finite or beyond those bounds are refused and counted; a voltage or torque
that cannot be read draws no arrow (counted as ``arrows not drawn``).
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from aeropend_msgs_util.cdr import PIVOT, CdrError, decode_joint_state, joint_value
from aeropend_msgs_util.plausible import ENCODER_LIMIT, REFERENCE_LIMIT, pivot_sample
from aeropend_msgs_util.runtime.inputs import (
    GuardedInput,
    corroborate,
    follow_sim_time,
    with_message_info,
)
from aeropend_msgs_util.runtime.messages import NS_PER_S
from aeropend_msgs_util.runtime.params import Spec, ValidatedParameters
from aeropend_msgs_util.runtime.qos import CONTROL_QOS
from aeropend_msgs_util.runtime.spin import node_main
from aeropend_msgs_util.runtime.status import Diagnostics

from ..drawing import (
    ARROW,
    ARROW_PER_NEWTON_METRE,
    ARROW_PER_VOLT,
    BOX,
    CYLINDER,
    SPHERE,
    TEXT,
    RigDrawing,
)
from .rig_params import declare_rig

MARKER_TYPES = {
    CYLINDER: Marker.CYLINDER,
    SPHERE: Marker.SPHERE,
    BOX: Marker.CUBE,
    ARROW: Marker.ARROW,
    TEXT: Marker.TEXT_VIEW_FACING,
}
MARKER_NS = 'aeropend'
VOLTAGE_JOINTS = ('left_motor', 'right_motor')


class VizNode(ValidatedParameters, Node):
    """The viz node: one marker array of the rig per period of sim time."""

    def __init__(self, **kwargs):
        super().__init__('viz', **kwargs)
        self.rig = declare_rig(self)
        p = self.declare_validated(
            [
                Spec('rate_hz', 50.0, 'marker arrays per second of sim time', min=0.1, max=1000.0),
                Spec(
                    'frame_id',
                    'world',
                    'fixed frame the markers are drawn in',
                    check=lambda v: None if v.strip() else "'frame_id' must not be empty",
                ),
                Spec(
                    'arrow_per_volt',
                    ARROW_PER_VOLT,
                    'thrust arrow length per motor volt [m/V]',
                    min=0.0,
                    max=1.0,
                ),
                Spec(
                    'arrow_per_newton_metre',
                    ARROW_PER_NEWTON_METRE,
                    'thrust arrow length per N m of applied '
                    'torque, on a rig without a voltage model [m/(N m)]',
                    min=0.0,
                    max=100.0,
                ),
            ]
        )
        self.drawing = RigDrawing(self.rig)
        self._configure(p)
        self.voltages = self.rig.has_voltage_model
        self.slot: int | None = None  # the sim-time period last drawn
        self.reference: float | None = None
        self.arrow_data: bytes | None = None  # newest voltages (or applied torque), raw
        self.drawn = self.arrows_missed = 0
        self.pub = self.create_publisher(MarkerArray, 'markers', CONTROL_QOS)
        self.array = self._markers()
        self.set_sim_time = follow_sim_time(self)
        self.encoder_in = GuardedInput(
            self,
            JointState,
            'encoder',
            CONTROL_QOS,
            # (never the controllers' two turns: a rod that spun past them is still drawn)
            read=lambda d: pivot_sample(d, 'position', ENCODER_LIMIT),
            on_sample=self._on_encoder,
            on_new_timeline=self._start_over,
        )
        self.reference_in = GuardedInput(
            self,
            JointState,
            'reference',
            CONTROL_QOS,
            read=lambda d: pivot_sample(d, 'position', REFERENCE_LIMIT),
            on_sample=self._on_reference,
            on_new_timeline=lambda ns: self._forget_reference(),
        )
        corroborate(self.encoder_in, self.reference_in)
        # Only the newest arrow sample matters, and only at 50 Hz: kept as bytes, read
        # when drawn (not 1000 times a second).
        self.arrow_sub = self.create_subscription(
            JointState,
            'motor_voltages' if self.voltages else 'applied_torque',
            with_message_info(self._on_arrow),
            CONTROL_QOS,
            raw=True,
        )
        self.diagnostics = Diagnostics(
            self,
            lambda: {
                'drawn': self.drawn,
                'arrows not drawn': self.arrows_missed,
                **self.encoder_in.counters(),
                **self.reference_in.counters(),
            },
        )

    def _configure(self, p) -> None:
        self.period_ns = max(1, int(round(NS_PER_S / p['rate_hz'])))
        self.frame_id = p['frame_id']
        self.arrow_per_volt = p['arrow_per_volt']
        self.arrow_per_newton_metre = p['arrow_per_newton_metre']

    def on_change(self, changed):
        """Apply accepted changes; the next sample is drawn in the new period and frame."""
        self._configure(self.parameter_values())
        self.slot = None  # (a slot of the old period: the next sample is drawn)
        for m in self.array.markers:
            m.header.frame_id = self.frame_id

    def _markers(self) -> MarkerArray:
        """One Marker per part, built once (refilled for every array)."""
        array = MarkerArray()
        for i, part in enumerate(self.drawing.parts(0.0)):
            m = Marker(
                ns=MARKER_NS,
                id=i,
                type=MARKER_TYPES[part.shape],
                action=Marker.ADD,
                lifetime=Duration(sec=0, nanosec=0),
                frame_locked=False,
            )
            m.header.frame_id = self.frame_id
            array.markers.append(m)
        return array

    # -- inputs ---------------------------------------------------------------------------
    def _start_over(self, ns: int) -> None:
        self.slot = None
        self._forget_reference()

    def _forget_reference(self) -> None:
        self.reference = None

    def _on_reference(self, ns: int, r: float) -> None:
        self.reference = r

    def _on_arrow(self, data: bytes, info) -> None:
        self.arrow_data = data

    def _on_encoder(self, ns: int, theta: float) -> None:
        slot = ns // self.period_ns
        if self.slot is not None and slot <= self.slot:
            return
        self.slot = slot
        self.set_sim_time(ns)
        self.pub.publish(self.draw(ns, theta))
        self.drawn += 1

    # -- drawing --------------------------------------------------------------------------
    def _thrusts(self) -> tuple[float, ...]:
        """Arrow lengths [m] from the newest voltages or applied torque; none if unreadable."""
        data = self.arrow_data
        if data is None:
            return ()
        try:
            if self.voltages:
                fields = decode_joint_state(data)
                # (a voltage without its name is no voltage: the arrow is not drawn)
                volts = dict(zip(fields.name, fields.effort, strict=False))
                values = tuple(volts[j] * self.arrow_per_volt for j in VOLTAGE_JOINTS)
            else:
                _, tau, why = joint_value(data, PIVOT, 'effort')
                if why is not None:
                    raise CdrError(why)
                values = (tau * self.arrow_per_newton_metre,)
        except (CdrError, KeyError):
            values = ()
        if not all(math.isfinite(v) for v in values) or not values:
            self.arrows_missed += 1
            return ()
        return values

    def draw(self, ns: int, theta: float) -> MarkerArray:
        """Return the array for the encoder sample (``ns``, ``theta``)."""
        r = self.reference
        label = f't = {ns / NS_PER_S:.2f} s   θ = {theta:.3f} rad' + (
            f'   r = {r:.3f} rad' if r is not None else ''
        )
        sec, nanosec = divmod(ns, NS_PER_S)
        # strict: the markers were built from parts(), whose list has the same length for
        # every angle, reference, thrusts and label (RigDrawing.parts)
        for m, part in zip(
            self.array.markers,
            self.drawing.parts(theta, r, self._thrusts(), label),
            strict=True,
        ):
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
            pose = m.pose
            pose.position.x, pose.position.y, pose.position.z = part.position
            o = pose.orientation
            o.x, o.y, o.z, o.w = part.orientation
            m.scale.x, m.scale.y, m.scale.z = part.scale
            m.color.r, m.color.g, m.color.b, m.color.a = part.color
            if part.points:
                m.points = [Point(x=x, y=y, z=z) for x, y, z in part.points]
            m.text = part.text
        return self.array


def main(args=None):
    """Run the viz node until shutdown."""
    return node_main(VizNode, args)


if __name__ == '__main__':
    main()
