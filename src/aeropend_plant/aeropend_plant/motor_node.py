"""motor: torque command → clamped motor voltages → the torque they really produce.

Subscribes ``torque_command``; publishes ``applied_torque`` (what the rod feels, after
the voltage clamp, stamped like the command it answers) and ``motor_voltages``.

Watchdog: on every /clock tick, if the newest command is older than ``watchdog_timeout``
of sim time plus one clock period (or none has come yet by then), both motors are
switched off and zero torque is published for that tick, so a dead controller leaves the
rod unpowered and a lockstep plant keeps stepping.
"""

from __future__ import annotations

import math

from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from aeropend_msgs_util.messages import joint_state, seconds_to_ns, stamp_ns, time_to_ns
from aeropend_msgs_util.params import Spec, ValidatedParameters
from aeropend_msgs_util.qos import CLOCK_QOS, CONTROL_QOS
from aeropend_msgs_util.spin import node_main

from .motor import MODES, MotorAllocator, MotorOutput
from .rig_params import declare_rig

MOTOR_JOINTS = ('left_motor', 'right_motor')


class MotorNode(ValidatedParameters, Node):

    def __init__(self, **kwargs):
        super().__init__('motor', **kwargs)
        self.rig = declare_rig(self)
        default_mode = 'differential' if self.rig.has_voltage_model else 'passthrough'
        p = self.declare_validated([
            Spec('mode', default_mode, 'torque allocation to the motors', choices=MODES),
            Spec('v_min', 0.0, 'lowest motor voltage [V]', min=-100.0, max=100.0),
            Spec('v_max', 24.0, 'highest motor voltage [V]', min=-100.0, max=100.0),
            Spec('watchdog_timeout', 0.05, 'sim seconds without a command before the '
                 'motors are switched off', min=1e-4, max=60.0),
        ])
        self.allocator = self._make_allocator(p)
        self.last_command_ns: int | None = None
        self.previous_tick: int | None = None
        self.tripped = False
        self.applied_pub = self.create_publisher(JointState, 'applied_torque', CONTROL_QOS)
        self.voltage_pub = None
        if self.allocator.mode == 'passthrough':
            self.get_logger().info(
                f'{self.rig.name} has no voltage model: torque passes through, clamped to '
                f'[0, {self.rig.tau_max}] N m; motor_voltages is not published')
        else:
            self.voltage_pub = self.create_publisher(JointState, 'motor_voltages',
                                                     CONTROL_QOS)
        self.create_subscription(JointState, 'torque_command', self._on_command, CONTROL_QOS)
        self.create_subscription(ClockMsg, '/clock', self._on_clock, CLOCK_QOS)

    def _make_allocator(self, p) -> MotorAllocator:
        return MotorAllocator(p['mode'], left_fit=self.rig.left_fit,
                              right_fit=self.rig.right_fit, v_min=p['v_min'],
                              v_max=p['v_max'], tau_max=self.rig.tau_max)

    def validate(self, values):
        try:
            self._make_allocator(values)
        except ValueError as exc:
            return str(exc)
        return None

    def on_change(self, changed):
        self.allocator = self._make_allocator(self.parameter_values())

    def _publish(self, ns: int, out: MotorOutput) -> None:
        self.applied_pub.publish(joint_state(ns, effort=[out.tau_applied]))
        if self.voltage_pub is not None:
            self.voltage_pub.publish(joint_state(ns, MOTOR_JOINTS,
                                                 effort=[out.v_left, out.v_right]))

    def _on_command(self, msg: JointState) -> None:
        if not msg.effort or not math.isfinite(msg.effort[0]):
            self.get_logger().error('torque_command without a finite effort: motors off',
                                    throttle_duration_sec=1.0)
            return
        ns = stamp_ns(msg)
        if self.last_command_ns is not None and ns < self.last_command_ns:
            # One writer, delivered in order: an older stamp is a new timeline (it may
            # come before the /clock that says so).
            self.get_logger().warning(
                f'command time went back from {self.last_command_ns / 1e9:g} s to '
                f'{ns / 1e9:g} s: following the new timeline')
        self.last_command_ns = ns
        if self.tripped:
            self.tripped = False
            self.get_logger().info('commands are back: watchdog cleared')
        self._publish(ns, self.allocator.allocate(float(msg.effort[0])))

    def _on_clock(self, msg: ClockMsg) -> None:
        now = time_to_ns(msg.clock)
        if self.previous_tick is not None and now < self.previous_tick:
            # Sim time went backwards (a restarted plant, a looping replay): commands of
            # the old timeline must neither block new ones nor keep the watchdog quiet.
            self.get_logger().warning(
                f'sim time jumped back from {self.previous_tick / 1e9:g} s to {now / 1e9:g} s:'
                f' command history cleared')
            self.last_command_ns = None
            self.previous_tick = None
        # At tick k the newest command is normally the one for tick k-1: allow one clock
        # period on top of the timeout, or a slow plant would trip the watchdog every tick.
        period = now - self.previous_tick if self.previous_tick is not None else 0
        self.previous_tick = now
        timeout = seconds_to_ns(self.get_parameter('watchdog_timeout').value) + max(period, 0)
        last = self.last_command_ns if self.last_command_ns is not None else 0
        # |now - last|: a command far *ahead* of the clock is an old timeline's in flight
        # across a jump back, not a fresh one (one tick ahead is normal in lockstep).
        if abs(now - last) <= timeout:
            return
        if not self.tripped:
            self.tripped = True
            self.get_logger().warning(
                f'no torque command for {(now - last) / 1e9:.3f} s of sim time: motors off')
        self._publish(now, self.allocator.off())


def main(args=None):
    return node_main(MotorNode, args)


if __name__ == '__main__':
    main()
