"""motor: torque command → clamped motor voltages → the torque they really produce.

Subscribes ``torque_command``; publishes ``applied_torque`` (what the rod feels, after
the voltage clamp, stamped like the command it answers) and ``motor_voltages``.

Watchdog: on every /clock tick, if the newest command is further from the tick than
``watchdog_timeout`` of sim time plus one clock period (older, or that far ahead of the
clock), or none has come yet by then, both motors are
switched off and zero torque is published for that tick, so a dead controller leaves the
rod unpowered and a lockstep plant keeps stepping. Tripping and clearing are logged once.

Outage (``outage``: [start, end] of sim time, empty by default): for commands stamped in
[start, end) both motors are off and the rod gets nothing, as when a supply drops out; the
``applied_torque`` says so, so a controller's anti-windup sees the shortfall (issue 21).

Commands are admitted (a :class:`~aeropend_msgs_util.runtime.inputs.GuardedInput`) from
one writer (a second publisher on ``torque_command`` is refused and said, until the first
has gone silent and the newcomer's numbers confirm it: a restarted controller takes
over), for joint ``pivot``, finite and within ten times what the motors can give at
``v_max``, and in line with the command timeline: a command stamped back (a restarted
plant) is obeyed once /clock confirms the new timeline, never on its own.
"""

from __future__ import annotations

from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from aeropend_msgs_util.plausible import clock_sample, pivot_sample
from aeropend_msgs_util.runtime.inputs import GuardedInput, follow_sim_time
from aeropend_msgs_util.runtime.messages import NS_PER_S, JointSample, seconds_to_ns
from aeropend_msgs_util.runtime.params import Spec, ValidatedParameters
from aeropend_msgs_util.runtime.qos import CLOCK_QOS, CONTROL_QOS
from aeropend_msgs_util.runtime.spin import node_main
from aeropend_msgs_util.runtime.status import OK, WARN, Diagnostics, StateLog

from ..motor import MODES, MotorAllocator, MotorOutput, plausible_torque_limit
from .rig_params import declare_rig

MOTOR_JOINTS = ('left_motor', 'right_motor')


class MotorNode(ValidatedParameters, Node):
    """The motor node: torque commands in, applied torque and motor voltages out.

    Parameters are the rig's (``rig.*``) and ``allocation``, ``v_min``, ``v_max``,
    ``idle_torque``, ``gains``, ``outage`` and ``watchdog_timeout``, each with its
    descriptor; these seven can change at runtime. See the module docstring.
    """

    def __init__(self, **kwargs):
        super().__init__('motor', **kwargs)
        self.rig = declare_rig(self)
        default_mode = 'differential' if self.rig.has_voltage_model else 'passthrough'
        p = self.declare_validated(
            [
                Spec('allocation', default_mode, 'torque allocation to the motors', choices=MODES),
                Spec('v_min', 0.0, 'lowest motor voltage [V]', min=-100.0, max=100.0),
                Spec('v_max', 24.0, 'highest motor voltage [V]', min=-100.0, max=100.0),
                Spec(
                    'idle_torque',
                    0.0,
                    'differential: torque both motors give at least, the net '
                    'being the command (keeps a propeller out of its dead band) [N m]',
                    min=0.0,
                    max=1.0,
                ),
                Spec(
                    'gains',
                    [1.0, 1.0],
                    "torque each motor really gives over its fit's "
                    '[left, right] (a gain error the controllers do not know of)',
                ),
                Spec(
                    'outage',
                    [0.0, 0.0],
                    '[start, end] sim seconds in which both motors are off whatever the '
                    'command (a supply outage; start = end: none)',
                ),
                Spec(
                    'watchdog_timeout',
                    0.05,
                    'sim seconds without a command before the motors are switched off',
                    min=1e-4,
                    max=60.0,
                ),
            ]
        )
        self._configure(p)
        self.last_command_ns: int | None = None
        self.previous_tick: int | None = None
        self.tripped = False
        self.commands = 0
        self.trips = 0
        self.outage_samples = 0
        self.applied_pub = self.create_publisher(JointState, 'applied_torque', CONTROL_QOS)
        self._applied_msg = JointSample(field='effort')
        self.voltage_pub = None
        if self.allocator.mode == 'passthrough':
            self.get_logger().info(
                f'{self.rig.name} has no voltage model: torque passes through, clamped to '
                f'[0, {self.rig.tau_max}] N m; motor_voltages is not published'
            )
        else:
            self.voltage_pub = self.create_publisher(JointState, 'motor_voltages', CONTROL_QOS)
            self._voltage_msg = JointSample(MOTOR_JOINTS, field='effort')
        self.set_sim_time = follow_sim_time(self)
        self.command_in = GuardedInput(
            self,
            JointState,
            'torque_command',
            CONTROL_QOS,
            read=lambda d: pivot_sample(d, 'effort', self.torque_limit),
            on_sample=self._on_command,
            on_new_timeline=self._new_command_timeline,
            clock_ns=lambda: self.previous_tick,
        )
        # Every tick is taken (the plant is /clock's one writer; a second one is refused):
        # the watchdog follows time wherever it goes, and a command held for a jump is
        # judged again on each tick.
        self.clock_in = GuardedInput(
            self,
            ClockMsg,
            '/clock',
            CLOCK_QOS,
            read=clock_sample,
            on_sample=self._on_tick,
            ordered=False,
        )
        self.clock_in.peers = [self.command_in]
        self.state = StateLog.of(
            self, 'waiting for commands', warn_states=('watchdog tripped: motors off',)
        )
        self.diagnostics = Diagnostics(
            self,
            lambda: {
                'commands': self.commands,
                'watchdog trips': self.trips,
                'outage samples': self.outage_samples,
                **self.command_in.counters(),
                **self.clock_in.counters(),
            },
            level=lambda: WARN if self.tripped else OK,
            message=lambda: self.state.state,
        )

    def _configure(self, p) -> None:
        self.allocator = self._make_allocator(p)
        self.watchdog_ns = seconds_to_ns(p['watchdog_timeout'])
        self.torque_limit = plausible_torque_limit(self.rig, p['v_max'])
        self.outage_ns = tuple(seconds_to_ns(t) for t in p['outage'])

    def _make_allocator(self, p) -> MotorAllocator:
        return MotorAllocator(
            p['allocation'],
            left_fit=self.rig.left_fit,
            right_fit=self.rig.right_fit,
            v_min=p['v_min'],
            v_max=p['v_max'],
            tau_max=self.rig.tau_max,
            gains=tuple(p['gains']),
            idle_torque=p['idle_torque'],
        )

    def validate(self, values):
        """Refuse a bad ``outage``, or settings the motor allocator refuses, with why."""
        outage = list(values['outage'])
        if len(outage) != 2 or not 0.0 <= outage[0] <= outage[1] < 1e9:
            return f'outage must be [start, end] with 0 <= start <= end, got {outage}'
        try:
            self._make_allocator(values)
        except ValueError as exc:
            return str(exc)
        return None

    def on_change(self, changed):
        """Apply accepted changes: a new allocator, watchdog timeout and outage."""
        self._configure(self.parameter_values())

    def _publish(self, ns: int, out: MotorOutput) -> None:
        self.applied_pub.publish(self._applied_msg.fill(ns, out.tau_applied))
        if self.voltage_pub is not None:
            self.voltage_pub.publish(self._voltage_msg.fill(ns, out.v_left, out.v_right))

    def _new_command_timeline(self, stamp: int) -> None:
        self.last_command_ns = None

    def _on_command(self, ns: int, tau: float) -> None:
        self.last_command_ns = ns
        self.commands += 1
        if self.tripped:
            self.tripped = False
            self.state.set(
                'commanding', f'commands are back at t = {ns / NS_PER_S:g} s: watchdog cleared'
            )
        elif self.commands == 1:
            self.state.set('commanding')
        start, end = self.outage_ns
        if start <= ns < end:
            self.outage_samples += 1
            if self.outage_samples == 1:
                self.get_logger().info(f'outage: motors off from t = {ns / NS_PER_S:g} s')
            self._publish(ns, self.allocator.off())
            return
        self._publish(ns, self.allocator.allocate(tau))

    def _on_tick(self, now: int, _value) -> None:
        self.set_sim_time(now)
        if self.previous_tick is not None and now < self.previous_tick:
            # Sim time went back (a restarted plant, a looping replay): commands of the
            # old timeline must neither block new ones nor keep the watchdog quiet.
            self.get_logger().warning(
                f'sim time jumped back from {self.previous_tick / NS_PER_S:g} s to '
                f'{now / NS_PER_S:g} s: command history cleared'
            )
            self.last_command_ns = None
            self.previous_tick = None
        # At tick k the newest command is normally the one for tick k-1: allow one clock
        # period on top of the timeout, or a slow plant would trip the watchdog every tick.
        period = now - self.previous_tick if self.previous_tick is not None else 0
        self.previous_tick = now
        last = self.last_command_ns if self.last_command_ns is not None else 0
        # |now - last|: a command far *ahead* of the clock is not a fresh one either (one
        # tick ahead is normal: the command of a tick may come before the tick itself).
        if abs(now - last) <= self.watchdog_ns + max(period, 0):
            return
        if not self.tripped:
            self.tripped = True
            self.trips += 1
            self.state.set(
                'watchdog tripped: motors off',
                f'no torque command for {(now - last) / NS_PER_S:.3f} s of sim time'
                if now > last
                else f'the newest torque command is '
                f'{(last - now) / NS_PER_S:.3f} s ahead of the clock',
            )
        self._publish(now, self.allocator.off())


def main(args=None):
    """Run the motor node until SIGINT/SIGTERM; see ``runtime.spin.run_nodes``."""
    return node_main(MotorNode, args)


if __name__ == '__main__':
    main()
