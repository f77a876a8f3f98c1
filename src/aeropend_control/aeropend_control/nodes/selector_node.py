"""selector: forwards exactly one controller's torque command to the motor.

Controllers run side by side on the same encoder stream, each publishing on
``<name>/torque_command``; the selector forwards the active one's command, sample by
sample, to ``torque_command``. The active controller is a parameter
(``ros2 param set /ns/selector active_controller switched``) and may also follow a
schedule in sim time (``switch_times`` / ``switch_to``, applied at the first sample
stamped at or after each time, so scripted swaps are deterministic in lockstep). The
choice is published on the latched ``active_controller`` topic (std_msgs/String).

A request for an unknown controller, or for one that is not ready (no command within
``ready_timeout`` of sim time before the newest sample, e.g. a switched node whose LMI
design failed), is refused with a reason and nothing changes.

Each controller's commands are admitted from one writer, for joint ``pivot``, finite and
within ten times what the motors give, and in line with that controller's timeline. A
new timeline of the active controller (time went backwards: a restarted graph, a looping
replay), once the clock or a few samples confirm it, makes the selector forget the old
one and forward from there on. (A controller that merely lags the one it replaced is not
a jump: its commands up to the last forwarded stamp are dropped.) Scheduled switches
already made are not repeated.
"""

from __future__ import annotations


from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from aeropend_msgs_util.inputs import GuardedInput, corroborate, follow_sim_time
from aeropend_msgs_util.messages import JointSample, seconds_to_ns
from aeropend_msgs_util.params import Spec, ValidatedParameters
from aeropend_msgs_util.plausible import pivot_sample
from aeropend_msgs_util.qos import CONTROL_QOS, LATCHED_QOS
from aeropend_msgs_util.spin import node_main
from aeropend_msgs_util.status import Diagnostics

from aeropend_plant.motor import plausible_torque_limit
from aeropend_plant.rig_params import declare_rig


class SelectorNode(ValidatedParameters, Node):

    def __init__(self, **kwargs):
        super().__init__('selector', **kwargs)
        self.torque_limit = plausible_torque_limit(declare_rig(self))
        p = self.declare_validated([
            Spec('controllers', ['hinf', 'switched'], 'controller node names; each '
                 'publishes <name>/torque_command', read_only=True),
            Spec('active_controller', 'hinf', 'the controller whose command drives the motor'),
            Spec('switch_times', [0.0], 'sim times of scheduled switches [s] (empty-like '
                 '[0.0] with switch_to [""] means none)', read_only=True),
            Spec('switch_to', [''], 'controller to switch to at each switch time',
                 read_only=True),
            Spec('ready_timeout', 0.05, 'a controller is ready if it commanded within this '
                 'much sim time of the newest sample [s]', min=1e-4, max=60.0),
        ])
        self.names = list(p['controllers'])
        self.schedule = [(seconds_to_ns(t), c) for t, c in zip(p['switch_times'],
                                                                 p['switch_to']) if c]
        self.active = p['active_controller']
        self.latest: dict[str, tuple[int, float]] = {}
        self.last_forwarded = -1
        self.out = self.create_publisher(JointState, 'torque_command', CONTROL_QOS)
        self._msg = JointSample(field='effort')
        self.active_pub = self.create_publisher(String, 'active_controller', LATCHED_QOS)
        self.set_sim_time = follow_sim_time(self)   # from the commands it forwards
        self.inputs = [GuardedInput(
            self, JointState, f'{name}/torque_command', CONTROL_QOS,
            read=lambda d: pivot_sample(d, 'effort', self.torque_limit),
            on_sample=lambda ns, tau, n=name: self._on_command(n, ns, tau),
            on_new_timeline=lambda ns, n=name: self._new_timeline(n, ns))
            for name in self.names]
        corroborate(*self.inputs)   # the controllers answer the same encoder samples
        self.diagnostics = Diagnostics(
            self, lambda: {'active': self.active, **{k: v for i in self.inputs
                                                     for k, v in i.counters().items()}},
            message=lambda: f'forwarding {self.active}')
        self._announce()

    def validate(self, values):
        names = values['controllers']
        if len(set(names)) != len(names) or not names:
            return f"'controllers' must be distinct names, got {names}"
        if values['active_controller'] not in names:
            return (f"unknown controller {values['active_controller']!r}; "
                    f'controllers are {names}')
        if len(values['switch_times']) != len(values['switch_to']):
            return "'switch_times' and 'switch_to' must have the same length"
        for c in values['switch_to']:
            if c and c not in names:
                return f'switch_to names unknown controller {c!r}; controllers are {names}'
        if any(b <= a for a, b in zip(values['switch_times'], values['switch_times'][1:])):
            return "'switch_times' must be strictly increasing"
        if hasattr(self, 'latest') and values['active_controller'] != self.active:
            why = self._not_ready(values['active_controller'])
            if why:
                return why
        return None

    def on_change(self, changed):
        if 'active_controller' in changed and changed['active_controller'] != self.active:
            self._switch(changed['active_controller'], 'parameter')

    def _not_ready(self, name: str) -> str | None:
        if self.last_forwarded < 0:
            return None  # nothing has run yet: any controller may start
        timeout = seconds_to_ns(self.get_parameter('ready_timeout').value)
        stamp = self.latest.get(name, (None,))[0]
        if stamp is None or stamp < self.last_forwarded - timeout:
            return (f'controller {name!r} is not ready: no command within '
                    f'{timeout / 1e9:g} s of t = {self.last_forwarded / 1e9:g} s')
        return None

    def _switch(self, name: str, why: str) -> None:
        self.get_logger().info(f'active controller: {self.active} -> {name} ({why}, at '
                               f't = {max(self.last_forwarded, 0) / 1e9:g} s)')
        self.active = name
        self._announce()
        # If the new one already answered a sample not yet forwarded (the old one died
        # there), forward it now: nothing else would arrive to trigger it.
        stamp, tau = self.latest.get(name, (None, 0.0))
        if stamp is not None and stamp > self.last_forwarded:
            self._forward(stamp, tau)

    def _forward(self, ns: int, tau: float) -> None:
        self.last_forwarded = ns
        self.set_sim_time(ns)
        self.out.publish(self._msg.fill(ns, tau))

    def _announce(self) -> None:
        self.active_pub.publish(String(data=self.active))

    def _new_timeline(self, name: str, ns: int) -> None:
        if name == self.active:
            # time went backwards: forward the new timeline from its start
            self.latest.clear()
            self.last_forwarded = -1
        else:
            self.latest.pop(name, None)

    def _on_command(self, name: str, ns: int, tau: float) -> None:
        self.latest[name] = (ns, tau)
        if ns <= self.last_forwarded:
            return
        while self.schedule and self.schedule[0][0] <= ns:
            _, target = self.schedule.pop(0)
            if target == self.active:
                continue
            why = self._not_ready(target)
            if why:
                self.get_logger().error(f'scheduled switch refused: {why}')
                continue
            self._switch(target, 'schedule')
            # Keep the parameter in step with the schedule (ros2 param get tells the truth).
            self.set_parameters([Parameter('active_controller', value=target)])
        stamp, tau = self.latest.get(self.active, (None, 0.0))
        if stamp == ns and ns > self.last_forwarded:
            self._forward(ns, tau)


def main(args=None):
    return node_main(SelectorNode, args)


if __name__ == '__main__':
    main()
