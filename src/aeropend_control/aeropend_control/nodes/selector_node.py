"""selector: forwards exactly one controller's torque command to the motor.

Controllers run side by side on the same encoder stream, each publishing on
``<name>/torque_command``; the selector forwards the active one's command, sample by
sample, to ``torque_command``. The active controller is a parameter
(``ros2 param set /ns/selector active_controller switched``) and may also follow a
schedule in sim time (``switch_times`` / ``switch_to``, applied at the first sample
stamped at or after each time, so scripted swaps are deterministic in lockstep). The
choice is published on the latched ``active_controller`` topic (std_msgs/String).

A request for an unknown controller, or for one that is not ready, is refused with a
reason in one line (the parameter's refusal, which ``ros2 param set`` prints) and nothing
changes. Not ready: no command within ``ready_timeout`` of sim time before the newest
sample (e.g. a switched node whose LMI design failed); or its output is implausible: its
newest command was refused (not finite, beyond ten times what the motors give) or is
beyond what the motors give at all (``motor.most_torque``); or, with ``bumpless`` on and
the active controller not silent for ``ready_timeout`` (a swap away from a dead one is
what brings the motors back), it is not tracking: its newest command differs from the
forwarded one by more than ``bump_tolerance`` (5 %) of what the motors give. Why these
checks and that tolerance: docs/notes/nodes.md.

Each controller's commands are admitted from one writer, for joint ``pivot``, finite and
within ten times what the motors give, and in line with that controller's timeline. A
new timeline of the active controller (time went backwards: a restarted graph, a looping
replay), once the clock or a few samples confirm it, makes the selector forget the old
one and forward from there on. (A controller that merely lags the one it replaced is not
a jump: its commands up to the last forwarded stamp are dropped.) Scheduled switches
already made are not repeated.
"""

from __future__ import annotations

import itertools
from collections import deque

from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from aeropend_msgs_util.plausible import pivot_sample
from aeropend_msgs_util.runtime.inputs import GuardedInput, corroborate, follow_sim_time
from aeropend_msgs_util.runtime.messages import JointSample, seconds_to_ns
from aeropend_msgs_util.runtime.params import Spec, ValidatedParameters
from aeropend_msgs_util.runtime.qos import CONTROL_QOS, LATCHED_QOS
from aeropend_msgs_util.runtime.spin import node_main
from aeropend_msgs_util.runtime.status import Diagnostics
from aeropend_plant.motor import most_torque, plausible_torque_limit
from aeropend_plant.nodes.rig_params import declare_rig


class SelectorNode(ValidatedParameters, Node):
    """The selector node: forwards the active controller's torque command to the motor."""

    def __init__(self, **kwargs):
        super().__init__('selector', **kwargs)
        self.rig = declare_rig(self)
        self.torque_limit = plausible_torque_limit(self.rig)
        p = self.declare_validated(
            [
                Spec(
                    'controllers',
                    ['hinf', 'switched'],
                    'controller node names; each publishes <name>/torque_command',
                    read_only=True,
                ),
                Spec('active_controller', 'hinf', 'the controller whose command drives the motor'),
                Spec(
                    'switch_times',
                    [0.0],
                    'sim times of scheduled switches [s] (empty-like '
                    '[0.0] with switch_to [""] means none)',
                    read_only=True,
                ),
                Spec(
                    'switch_to',
                    [''],
                    'controller to switch to at each switch time',
                    read_only=True,
                ),
                Spec(
                    'ready_timeout',
                    0.05,
                    'a controller is ready if it commanded within this '
                    'much sim time of the newest sample [s]',
                    min=1e-4,
                    max=60.0,
                ),
                Spec(
                    'bumpless',
                    True,
                    'the controllers track the forwarded command: refuse a '
                    'swap to one whose newest command differs from it by more than '
                    'bump_tolerance (false for naive swaps)',
                ),
                Spec(
                    'bump_tolerance',
                    0.05,
                    'with bumpless: the largest difference from the '
                    'forwarded command a swap accepts, as a fraction of the most torque the '
                    'motors give',
                    min=0.0,
                    max=10.0,
                ),
            ]
        )
        self.most_torque = most_torque(self.rig)
        self.names = list(p['controllers'])
        self.schedule = [
            (seconds_to_ns(t), c)
            for t, c in zip(p['switch_times'], p['switch_to'], strict=True)
            if c
        ]
        self.active = p['active_controller']
        self.latest: dict[str, tuple[int, float]] = {}
        self.refused: dict[str, tuple[int, str]] = {}  # newest implausible command: why
        self.last_forwarded = -1
        self.recent: deque[tuple[int, float]] = deque()  # forwarded, ready_timeout back
        self.out = self.create_publisher(JointState, 'torque_command', CONTROL_QOS)
        self._msg = JointSample(field='effort')
        self.active_pub = self.create_publisher(String, 'active_controller', LATCHED_QOS)
        self.set_sim_time = follow_sim_time(self)  # from the commands it forwards
        self.inputs = [
            GuardedInput(
                self,
                JointState,
                f'{name}/torque_command',
                CONTROL_QOS,
                read=lambda d, n=name: self._read_command(n, d),
                on_sample=lambda ns, tau, n=name: self._on_command(n, ns, tau),
                on_new_timeline=lambda ns, n=name: self._new_timeline(n, ns),
            )
            for name in self.names
        ]
        corroborate(*self.inputs)  # the controllers answer the same encoder samples
        self.diagnostics = Diagnostics(
            self,
            lambda: {
                'active': self.active,
                **{k: v for i in self.inputs for k, v in i.counters().items()},
            },
            message=lambda: f'forwarding {self.active}',
        )
        self._announce()

    def validate(self, values):
        """Refuse a bad controller list or schedule, or a swap to one not ready, with why."""
        names = values['controllers']
        if len(set(names)) != len(names) or not names:
            return f"'controllers' must be distinct names, got {names}"
        if values['active_controller'] not in names:
            return f'unknown controller {values["active_controller"]!r}; controllers are {names}'
        if len(values['switch_times']) != len(values['switch_to']):
            return "'switch_times' and 'switch_to' must have the same length"
        for c in values['switch_to']:
            if c and c not in names:
                return f'switch_to names unknown controller {c!r}; controllers are {names}'
        if any(b <= a for a, b in itertools.pairwise(values['switch_times'])):
            return "'switch_times' must be strictly increasing"
        if hasattr(self, 'latest') and values['active_controller'] != self.active:
            why = self._not_ready(values['active_controller'])
            if why:
                return why
        return None

    def on_change(self, changed):
        """Swap to a newly accepted ``active_controller``."""
        if 'active_controller' in changed and changed['active_controller'] != self.active:
            self._switch(changed['active_controller'], 'parameter')

    def _read_command(self, name: str, data: bytes):
        stamp, tau, why = pivot_sample(data, 'effort', self.torque_limit)
        if why is not None:
            self.refused[name] = (stamp, why)
        return stamp, tau, why

    def _not_ready(self, name: str) -> str | None:
        """Why a swap to ``name`` is refused (see the module docstring), or None."""
        stamp, tau = self.latest.get(name, (None, None))
        refused = self.refused.get(name)
        if refused is not None and (stamp is None or refused[0] >= stamp):
            return (
                f'controller {name!r} is not ready: its newest command was refused '
                f'at t = {refused[0] / 1e9:g} s ({refused[1]})'
            )
        if self.last_forwarded < 0:
            return None  # nothing has run yet: any controller may start
        timeout = seconds_to_ns(self.get_parameter('ready_timeout').value)
        if stamp is None or stamp < self.last_forwarded - timeout:
            return (
                f'controller {name!r} is not ready: no command within '
                f'{timeout / 1e9:g} s of t = {self.last_forwarded / 1e9:g} s'
            )
        if abs(tau) > self.most_torque:
            return (
                f'controller {name!r} is not ready: its command {tau:.6g} N m at t = '
                f'{stamp / 1e9:g} s is beyond what the motors give '
                f'(+/-{self.most_torque:.4g} N m): it has wound up'
            )
        if not self.get_parameter('bumpless').value:
            return None
        if self.last_forwarded < stamp - timeout:
            return None  # the active one is silent (dead?): a bump beats the motors off
        tolerance = self.get_parameter('bump_tolerance').value * self.most_torque
        at, forwarded = self._forwarded_at(stamp)
        if abs(tau - forwarded) > tolerance:
            return (
                f'controller {name!r} is not tracking: its command {tau:.6g} N m at '
                f't = {stamp / 1e9:g} s differs from the forwarded {forwarded:.6g} N m '
                f'(t = {at / 1e9:g} s) by more than {tolerance:.4g} N m (bump_tolerance '
                f'{self.get_parameter("bump_tolerance").value:g} of '
                f'{self.most_torque:.4g} N m); try again, or set bumpless:=false'
            )
        return None

    def _forwarded_at(self, ns: int) -> tuple[int, float]:
        """Return the forwarded command at the newest stamp at or before ``ns``.

        The oldest kept if none is: what drove the plant when that command was computed.
        """
        for stamp, tau in reversed(self.recent):
            if stamp <= ns:
                return stamp, tau
        return self.recent[0]

    def _switch(self, name: str, why: str) -> None:
        self.get_logger().info(
            f'active controller: {self.active} -> {name} ({why}, at '
            f't = {max(self.last_forwarded, 0) / 1e9:g} s)'
        )
        self.active = name
        self._announce()
        # If the new one already answered a sample not yet forwarded (the old one died
        # there), forward it now: nothing else would arrive to trigger it.
        stamp, tau = self.latest.get(name, (None, 0.0))
        if stamp is not None and stamp > self.last_forwarded:
            self._forward(stamp, tau)

    def _forward(self, ns: int, tau: float) -> None:
        self.last_forwarded = ns
        self.recent.append((ns, tau))
        keep = ns - seconds_to_ns(self.get_parameter('ready_timeout').value)
        while self.recent[0][0] < keep:
            self.recent.popleft()
        self.set_sim_time(ns)
        self.out.publish(self._msg.fill(ns, tau))

    def _announce(self) -> None:
        self.active_pub.publish(String(data=self.active))

    def _new_timeline(self, name: str, ns: int) -> None:
        self.refused.pop(name, None)
        if name == self.active:
            # time went backwards: forward the new timeline from its start
            self.latest.clear()
            self.recent.clear()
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
    """Run the selector node until shutdown."""
    return node_main(SelectorNode, args)


if __name__ == '__main__':
    main()
