"""plant: integrates the nonlinear rig model and publishes the encoder angle and /clock.

In simulation the plant is the time source: it publishes /clock, and every other node
runs on sim time (``use_sim_time:=true``).

Modes:
- ``lockstep``: step k+1 is integrated only once the applied torque stamped t_k has
  arrived, so a run is deterministic and as fast as the graph goes. If none arrives within
  ``lockstep_timeout`` seconds of wall time (a dead motor or controller), the plant warns
  and steps on zero torque, the motors' fail-safe state, every 10 ms of wall time until
  a torque for its current step arrives again.
- ``realtime``: a steady wall-clock timer paces the steps; the last applied torque is
  held, for at most ``torque_timeout`` of sim time: then the rod is taken as unpowered
  (zero torque), as a motor driver's signal-loss fail-safe would, so a dead motor node
  never leaves the rod driven by a stale torque.

Step 0 is published once ``paused`` is false and, in lockstep, an ``applied_torque``
publisher is in the graph and every compatible subscriber the graph shows on ``encoder``
and ``/clock`` has matched the plant's writers, or 10 s have passed (a scenario runner
unpauses only after its recorder listens).
"""

from __future__ import annotations

import math

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from aeropend_msgs_util.matching import compatible
from aeropend_msgs_util.messages import NS_PER_S, clock, joint_state, stamp_ns
from aeropend_msgs_util.params import Spec, ValidatedParameters
from aeropend_msgs_util.qos import CLOCK_QOS, CONTROL_QOS
from aeropend_msgs_util.spin import node_main

from .model import Encoder, Pendulum
from .rig_params import declare_rig

#: lockstep start: wall seconds to wait for the graph's readers to match before step 0
MATCH_WAIT_S = 10.0


class PlantNode(ValidatedParameters, Node):

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        self.rig = declare_rig(self)
        p = self.declare_validated([
            Spec('mode', 'lockstep', 'lockstep: wait for each applied torque; '
                 'realtime: paced by the wall clock', choices=('lockstep', 'realtime'),
                 read_only=True),
            Spec('rate_hz', 1000.0, 'encoder and /clock rate [Hz]', min=1.0, max=10000.0,
                 read_only=True),
            Spec('substeps', 10, 'RK4 substeps per sample', min=1, max=1000),
            Spec('duration', 0.0, 'stop after this much sim time [s]; 0 runs forever',
                 min=0.0, max=1e6),
            Spec('initial_angle', 0.0, 'theta(0) [rad]', min=-math.pi, max=math.pi,
                 read_only=True),
            Spec('initial_velocity', 0.0, "theta'(0) [rad/s]", min=-100.0, max=100.0,
                 read_only=True),
            Spec('encoder_counts', 0, 'encoder counts per revolution; 0 = ideal',
                 min=0, max=1 << 30, read_only=True),
            Spec('noise_std', 0.0, 'encoder noise standard deviation [rad]', min=0.0,
                 max=1.0, read_only=True),
            Spec('noise_seed', 0, 'seed of the encoder noise', min=0, max=2**31 - 1,
                 read_only=True),
            Spec('paused', False, 'hold the simulation before step 0 (scenario runners '
                 'unpause once everything listens)'),
            Spec('lockstep_timeout', 1.0, 'lockstep: wall seconds to wait for an applied '
                 'torque before advancing with zero torque', min=0.001, max=3600.0),
            Spec('torque_timeout', 0.1, 'realtime: sim seconds an applied torque is held '
                 'before the rod is taken as unpowered', min=0.001, max=3600.0),
        ])
        self.mode = p['mode']
        self.dt_ns = int(round(NS_PER_S / p['rate_hz']))
        self.dt = self.dt_ns / NS_PER_S
        self.pendulum = Pendulum(self.rig, p['initial_angle'], p['initial_velocity'],
                                 p['substeps'])
        self.encoder = Encoder(p['encoder_counts'], p['noise_std'], p['noise_seed'])
        self.k = 0
        self.started = False
        self.finished = False
        self.tau = 0.0          # torque held over the current sample (realtime)
        self.tau_stamp = 0      # realtime: stamp of the torque held
        self._last_progress = None
        self.stalled = False    # lockstep: torques stopped coming; stepping on zero torque
        self._match_wait_since = None

        self.encoder_pub = self.create_publisher(JointState, 'encoder', CONTROL_QOS)
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
        self.create_subscription(JointState, 'applied_torque', self._on_torque, CONTROL_QOS)
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == 'realtime':
            self.create_timer(self.dt, self._realtime_tick, clock=self.wall)
        self.create_timer(0.01, self._supervise, clock=self.wall)
        self.get_logger().info(
            f'{self.rig.name}: J={self.rig.J:.6g} kg m^2, k_g={self.rig.k_g:.6g} N m, '
            f'b={self.rig.b:.6g} N m s/rad; {self.mode} at {p["rate_hz"]:g} Hz')

    def on_change(self, changed):
        if 'substeps' in changed:
            self.pendulum.substeps = changed['substeps']

    @property
    def t_ns(self) -> int:
        return self.k * self.dt_ns

    def _done(self) -> bool:
        duration = self.get_parameter('duration').value
        return duration > 0.0 and self.t_ns >= int(round(duration * NS_PER_S))

    def _publish(self) -> None:
        self.clock_pub.publish(clock(self.t_ns))
        theta = self.encoder.measure(self.pendulum.theta)
        self.encoder_pub.publish(joint_state(self.t_ns, position=[theta]))
        self._last_progress = self.wall.now()

    def _advance(self, tau: float) -> None:
        self.pendulum.advance(tau, self.dt)
        if not math.isfinite(self.pendulum.theta):
            self.get_logger().error('state became non-finite; stopping the simulation')
            self.finished = True
            return
        self.k += 1
        if self._done():
            self._publish()
            self.get_logger().info(f'reached duration at t = {self.t_ns / NS_PER_S:g} s')
            self.finished = True
            return
        self._publish()

    def _on_torque(self, msg: JointState) -> None:
        if not msg.effort or not math.isfinite(msg.effort[0]):
            self.get_logger().warning('applied_torque without a finite effort: ignored',
                                      throttle_duration_sec=1.0)
            return
        stamp = stamp_ns(msg)
        if self.mode == 'realtime':
            self.tau, self.tau_stamp = float(msg.effort[0]), stamp
            return
        if not self.started or self.finished or stamp != self.t_ns:
            return  # a duplicate, or a torque for a step we are not at
        self.tau = float(msg.effort[0])
        if self.stalled:
            self.stalled = False
            self.get_logger().info('applied torque is back: lockstep resumed')
        self._advance(self.tau)

    def _realtime_tick(self) -> None:
        if not self.started or self.finished:
            return
        timeout_ns = int(round(self.get_parameter('torque_timeout').value * NS_PER_S))
        if self.tau != 0.0 and self.t_ns - self.tau_stamp > timeout_ns:
            self.get_logger().warning(
                f'no applied torque since t = {self.tau_stamp / NS_PER_S:g} s: rod unpowered')
            self.tau = 0.0
        self._advance(self.tau)

    def _readers_matched(self) -> bool:
        """Whether every compatible subscriber the graph shows on encoder and /clock has
        matched our writers: a sample published before a reader matched is lost for it
        (volatile), and in lockstep a lost step-0 sample would stall the loop. Waits at
        most ``MATCH_WAIT_S`` (a reader the graph shows may never match), then starts
        anyway with a warning naming what did not match."""
        unmatched = []
        for pub, type_name in ((self.encoder_pub, 'sensor_msgs/msg/JointState'),
                               (self.clock_pub, 'rosgraph_msgs/msg/Clock')):
            readers = [i for i in self.get_subscriptions_info_by_topic(pub.topic_name)
                       if i.topic_type == type_name and compatible(pub.qos_profile,
                                                                   i.qos_profile)]
            if pub.get_subscription_count() < len(readers):
                unmatched.append(f'{pub.topic_name} ({pub.get_subscription_count()} of '
                                 f'{len(readers)} readers)')
        if not unmatched:
            return True
        if self._match_wait_since is None:
            self._match_wait_since = self.wall.now()
        waited = (self.wall.now() - self._match_wait_since).nanoseconds / NS_PER_S
        if waited < MATCH_WAIT_S:
            return False
        self.get_logger().warning(
            f'starting although not every reader matched within {MATCH_WAIT_S:g} s: '
            f'{", ".join(unmatched)}; their first samples may be lost')
        return True

    def _supervise(self) -> None:
        if self.finished:
            return
        if not self.started:
            if self.get_parameter('paused').value:
                return
            if self.mode == 'lockstep' and self.count_publishers('applied_torque') == 0:
                return
            if self.mode == 'lockstep' and not self._readers_matched():
                return
            self.started = True
            self.get_logger().info('starting the simulation')
            self._publish()
            return
        if self.mode != 'lockstep':
            return
        waited = (self.wall.now() - self._last_progress).nanoseconds / NS_PER_S
        if not self.stalled and waited > self.get_parameter('lockstep_timeout').value:
            self.stalled = True
            self.get_logger().warning(
                f'no applied torque for t = {self.t_ns / NS_PER_S:g} s within '
                f'{waited:.2f} s: stepping on zero torque (fail-safe) until one comes')
        if self.stalled:
            # One step per supervision tick: sim time keeps moving, so the motor's
            # watchdog trips and the loop can run on its zero-torque answers.
            self._advance(0.0)


def main(args=None):
    return node_main(PlantNode, args)


if __name__ == '__main__':
    main()
