"""plant: integrates the nonlinear rig model and publishes the encoder angle and /clock.

In simulation the plant is the time source: it publishes /clock, and every other node
runs on sim time (``use_sim_time:=true``).

Modes:
- ``realtime`` (default; runs by hand): sim time follows the wall clock. A steady 1/rate
  timer publishes every sample that is due, so a tick that comes late (a loaded machine)
  catches up with a burst of samples rather than letting sim time fall behind; only a
  stall of more than ``pacing.MAX_BEHIND_S`` (a suspended process) skips sim time, with a
  warning. The newest applied torque is held, for at most ``torque_timeout`` of sim time:
  then the rod is taken as unpowered (zero torque), as a motor driver's signal-loss
  fail-safe would, so a dead motor node never leaves the rod driven by a stale torque.
  Whether the machine keeps the loop's rate is judged every second over the last
  ``KEEP_UP_WINDOW_S`` of wall time (``loopstats.LoopHeadroom``: the median torque
  within a few periods of its sample): ``keeping up`` on diagnostics, and once, in
  plain words with what to try, when it does not.
- ``lockstep`` (scenarios, tests): step k+1 is integrated only once the applied torque
  stamped t_k has arrived, so a run is deterministic and as fast as the graph goes. If
  none arrives within ``lockstep_timeout`` seconds of wall time (a dead motor or
  controller), the plant warns and steps on zero torque, the motors' fail-safe state,
  every 10 ms of wall time until a torque for its current step arrives again.

Step 0 is published once ``paused`` is false and, in lockstep, an ``applied_torque``
publisher is in the graph and every compatible subscriber the graph shows on ``encoder``
and ``/clock`` has matched the plant's writers, or 10 s have passed (a scenario runner
unpauses only after its recorder listens). With ``duration`` set, the plant stops there,
waits for its readers to have the last sample, and its executable exits.

Applied torques are admitted from one writer only (the motor), with a finite ``effort``
for joint ``pivot`` within ten times what the rig's motors can give, stamped at or
before the plant's current sample; anything else is refused, counted, and said.

The pacing decisions and the states (``PlantState``) are ROS-free, in
``aeropend_plant.pacing``; this class wires them to the timers, the inputs and the log.
"""

from __future__ import annotations

import math
import time
from collections import deque

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from aeropend_msgs_util.loopstats import LoopHeadroom, LoopStats
from aeropend_msgs_util.plausible import pivot_sample
from aeropend_msgs_util.runtime.inputs import GuardedInput, count_lag, follow_sim_time
from aeropend_msgs_util.runtime.matching import compatible
from aeropend_msgs_util.runtime.messages import NS_PER_S, ClockSample, JointSample
from aeropend_msgs_util.runtime.params import ParameterError, Spec, ValidatedParameters
from aeropend_msgs_util.runtime.qos import CLOCK_QOS, CONTROL_QOS
from aeropend_msgs_util.runtime.spin import node_main
from aeropend_msgs_util.runtime.status import OK, WARN, Diagnostics, StateLog, Throttle
from aeropend_msgs_util.streams import Tally

from ..model import Encoder, Pendulum, TorqueDisturbance
from ..motor import plausible_torque_limit
from ..pacing import WARN_STATES, HeldTorque, LockstepPacer, PlantState, RealtimePacer
from .rig_params import declare_rig

#: lockstep start: wall seconds to wait for the graph's readers to match before step 0
MATCH_WAIT_S = 10.0
#: realtime: wall seconds over which the plant judges whether the machine keeps its rate
#: (long enough for a median of thousands of samples, short enough to say it in seconds)
KEEP_UP_WINDOW_S = 5.0
#: realtime: the rate that a small machine holds for separate processes (the README)
SMALL_MACHINE_RATE_HZ = 250.0


class PlantNode(ValidatedParameters, Node):
    """The plant node: the rig's nonlinear model, stepped in realtime or lockstep."""

    exit_when_finished = True

    def __init__(self, **kwargs):
        super().__init__('plant', **kwargs)
        self.rig = declare_rig(self)
        p = self.declare_validated(
            [
                Spec(
                    'mode',
                    'realtime',
                    'realtime: paced by the wall clock; lockstep: wait for each applied torque',
                    choices=('realtime', 'lockstep'),
                    read_only=True,
                ),
                Spec(
                    'rate_hz',
                    1000.0,
                    'encoder and /clock rate [Hz]',
                    min=1.0,
                    max=10000.0,
                    read_only=True,
                ),
                Spec('substeps', 10, 'RK4 substeps per sample', min=1, max=1000),
                Spec(
                    'duration',
                    0.0,
                    'stop after this much sim time [s]; 0 runs forever',
                    min=0.0,
                    max=1e6,
                ),
                Spec(
                    'initial_angle',
                    0.0,
                    'theta(0) [rad]',
                    min=-math.pi,
                    max=math.pi,
                    read_only=True,
                ),
                Spec(
                    'initial_velocity',
                    0.0,
                    "theta'(0) [rad/s]",
                    min=-100.0,
                    max=100.0,
                    read_only=True,
                ),
                Spec(
                    'encoder_counts',
                    0,
                    'encoder counts per revolution; 0 = ideal',
                    min=0,
                    max=1 << 30,
                    read_only=True,
                ),
                Spec(
                    'noise_std',
                    0.0,
                    'encoder noise standard deviation [rad]',
                    min=0.0,
                    max=1.0,
                    read_only=True,
                ),
                Spec(
                    'noise_seed',
                    0,
                    'seed of the encoder noise',
                    min=0,
                    max=2**31 - 1,
                    read_only=True,
                ),
                Spec(
                    'disturbance_times',
                    [0.0],
                    'instants a disturbance torque takes each of disturbance_values [s]',
                    read_only=True,
                ),
                Spec(
                    'disturbance_values',
                    [0.0],
                    "torque on the rod besides the motors' from "
                    'each instant on [N m] (a constant bias: times [0], values [d])',
                    read_only=True,
                ),
                Spec(
                    'paused',
                    False,
                    'hold the simulation before step 0 (scenario runners '
                    'unpause once everything listens)',
                ),
                Spec(
                    'lockstep_timeout',
                    1.0,
                    'lockstep: wall seconds to wait for an applied '
                    'torque before advancing with zero torque',
                    min=0.001,
                    max=3600.0,
                ),
                Spec(
                    'torque_timeout',
                    0.1,
                    'realtime: sim seconds an applied torque is held '
                    'before the rod is taken as unpowered',
                    min=0.001,
                    max=3600.0,
                ),
            ]
        )
        self.mode = p['mode']
        self.dt_ns = int(round(NS_PER_S / p['rate_hz']))
        self.dt = self.dt_ns / NS_PER_S
        self.pendulum = Pendulum(
            self.rig, p['initial_angle'], p['initial_velocity'], p['substeps']
        )
        self.encoder = Encoder(p['encoder_counts'], p['noise_std'], p['noise_seed'])
        try:
            self.disturbance = TorqueDisturbance(p['disturbance_times'], p['disturbance_values'])
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.held = HeldTorque(int(round(p['torque_timeout'] * NS_PER_S)))  # realtime
        self.lockstep = LockstepPacer(p['lockstep_timeout'])
        self.pacer = RealtimePacer(self.dt_ns)
        self._read_parameters(p)
        self.k = 0
        self.started = False
        self.finished = False
        self.failed = False  # the executable exits non-zero
        self._match_wait_since = None
        self.catch_ups = Tally()  # realtime: those late by over 50, 100, 200, 500 ms
        self.torque_limit = plausible_torque_limit(self.rig)
        self.set_sim_time = follow_sim_time(self)  # the plant is the clock
        self.loop = LoopStats() if self.mode == 'realtime' else None
        self.rate_hz = p['rate_hz']
        self.keeping_up: list[str] | None = None  # realtime: shortfall of the last window
        self._rate_marks: deque[tuple[int, dict]] = deque()  # (wall ns, figures) a second
        self._said_behind = False

        self.encoder_pub = self.create_publisher(JointState, 'encoder', CONTROL_QOS)
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
        self._encoder_msg, self._clock_msg = JointSample(), ClockSample()
        self.torque_in = GuardedInput(
            self,
            JointState,
            'applied_torque',
            CONTROL_QOS,
            read=self._read_torque,
            on_sample=self._on_torque,
            ordered=False,
        )
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.state = StateLog.of(self, PlantState.WAITING, warn_states=WARN_STATES)
        self._log = Throttle(self.get_logger(), period=5.0)
        if self.mode == 'realtime':
            self.create_timer(self.dt, self._realtime_tick, clock=self.wall)
        self.create_timer(0.01, self._supervise, clock=self.wall)
        self.diagnostics = Diagnostics(
            self,
            self._diagnostic_values,
            level=lambda: WARN if self.keeping_up or self.state.state.warns else OK,
            message=self._diagnostic_message,
        )
        self.get_logger().info(
            f'{self.rig.name}: J={self.rig.J:.6g} kg m^2, k_g={self.rig.k_g:.6g} N m, '
            f'b={self.rig.b:.6g} N m s/rad; {self.mode} at {p["rate_hz"]:g} Hz'
            + (f'; thrust lags {self.rig.motor_lag:g} s' if self.rig.motor_lag else '')
            + (
                f'; disturbance torque {list(self.disturbance.values)} N m from t = '
                f'{list(self.disturbance.times)} s'
                if self.disturbance
                else ''
            )
        )

    def _read_parameters(self, p) -> None:
        self.end_ns = int(round(p['duration'] * NS_PER_S)) if p['duration'] > 0 else None
        self.paused = p['paused']
        self.lockstep.timeout_s = p['lockstep_timeout']
        self.held.timeout_ns = int(round(p['torque_timeout'] * NS_PER_S))

    def on_change(self, changed):
        """Apply accepted changes (``substeps`` to the integrator at once)."""
        if 'substeps' in changed:
            self.pendulum.substeps = changed['substeps']
        self._read_parameters(self.parameter_values())

    def _loop_values(self) -> dict:
        """Return what ``LoopHeadroom.between`` reads (of diagnostics' values)."""
        loop = (
            {} if self.loop is None else {f'loop {k}': v for k, v in self.loop.snapshot().items()}
        )
        return {
            't': self.t_ns / NS_PER_S,
            'rate': self.rate_hz,
            'late ticks': self.late_ticks,
            **self.catch_ups.as_dict(),
            'sim time skipped': self.skipped_ns / NS_PER_S,
            **loop,
        }

    def _diagnostic_values(self) -> dict:
        keeping_up = (
            {}
            if self.loop is None
            else {
                'keeping up': (
                    'not judged yet'
                    if self.keeping_up is None
                    else 'no: ' + '; '.join(self.keeping_up)
                    if self.keeping_up
                    else 'yes'
                )
            }
        )
        return {
            'theta': self.pendulum.theta,
            'mode': self.mode,
            **self._loop_values(),
            **keeping_up,
            **self.torque_in.counters(),
        }

    def _diagnostic_message(self) -> str:
        return self.state.state + (
            f'; not keeping up at {self.rate_hz:g} Hz' if self.keeping_up else ''
        )

    def _wall_ns(self) -> int:
        # (the pacing clock, for the loop's figures too: one clock, which a test can drive)
        return self.wall.now().nanoseconds

    def _judge_rate(self) -> None:
        """Judge whether the machine kept the loop's rate (realtime, every second of wall time).

        Over the last ``KEEP_UP_WINDOW_S``, by the median answer: the loop late for
        seconds, not one moment of it (a process starting beside it: stalls are said on
        their own, as they come); said once, plainly, when it did not.
        """
        now = self._wall_ns()
        marks = self._rate_marks
        if marks and now - marks[-1][0] < NS_PER_S:
            return
        marks.append((now, self._loop_values()))
        window_ns = int(KEEP_UP_WINDOW_S * NS_PER_S)
        while len(marks) > 1 and now - marks[1][0] >= window_ns:
            marks.popleft()
        if now - marks[0][0] < window_ns:
            return
        headroom = LoopHeadroom.between(marks[0][1], marks[-1][1])
        if headroom.p50_ms is None:  # no torque came: a missing motor, not a slow machine
            self.keeping_up = None
            return
        self.keeping_up = headroom.shortfall(stalls=False, tail=False)
        if self.keeping_up and not self._said_behind:
            self._said_behind = True
            self.get_logger().warning(
                f'this machine is not keeping up with this graph at {self.rate_hz:g} Hz: '
                f'over the last {KEEP_UP_WINDOW_S:g} s, {"; ".join(self.keeping_up)}, '
                f'{headroom.late_fraction:.0%} of periods late. {self._advice()}'
            )

    def _advice(self) -> str:
        """Return what to try when the machine does not keep up.

        From what the plant can know: the nodes it sees in the graph, and those sharing its
        own process (its executor).
        """
        nodes = len([n for n in self.get_node_names() if not n.startswith('_')])
        here = len(self.executor.get_nodes()) if self.executor is not None else 1
        lower = (
            f'rate_hz:={SMALL_MACHINE_RATE_HZ:g}'
            if self.rate_hz > SMALL_MACHINE_RATE_HZ
            else 'a lower rate_hz'
        )
        if here > 1:
            return (
                f'{here} nodes share this process already: try {lower} for the plant '
                f'and the controller.'
            )
        return (
            f'{nodes} node{"s" if nodes != 1 else ""} in the graph, this plant in a '
            f'process of its own: each period wakes up every process of the loop. Try '
            f'{lower} for the plant and the controller, or the one-process graph '
            f'executable (ros2 run aeropend_control graph).'
        )

    @property
    def t_ns(self) -> int:
        """The sim time of the current sample [ns]."""
        return self.k * self.dt_ns

    @property
    def tau(self) -> float:
        """The torque held over the current sample (realtime; lockstep: the last one)."""
        return self.held.tau

    @property
    def tau_stamp(self) -> int:
        """Realtime: the stamp of the torque held."""
        return self.held.stamp

    @property
    def stalled(self) -> bool:
        """Lockstep: torques stopped coming; stepping on zero torque."""
        return self.state.state is PlantState.STALLED

    @property
    def late_ticks(self) -> int:
        """Realtime: ticks that found more than one sample due."""
        return self.pacer.late_ticks

    @property
    def skipped_ns(self) -> int:
        """Realtime: sim time skipped after stalls [ns]."""
        return self.pacer.skipped_ns

    def _publish(self) -> None:
        ns = self.t_ns
        self.set_sim_time(ns)
        self.clock_pub.publish(self._clock_msg.fill(ns))
        self.encoder_pub.publish(
            self._encoder_msg.fill(ns, self.encoder.measure(self.pendulum.theta))
        )
        if self.loop is not None:
            self.loop.published_sample(self.k, self._wall_ns())
        else:
            self.lockstep.published(time.monotonic())

    def _advance(self, tau: float) -> None:
        # (tau + 0.0 would turn -0.0 into 0.0: a disturbance only when there is one; it acts
        # on the rod without the motors' lag, which the pendulum integrates: model.py)
        d = self.disturbance.at(self.t_ns / NS_PER_S) if self.disturbance else None
        self.pendulum.advance(tau, self.dt, d)
        if not math.isfinite(self.pendulum.theta):
            self.get_logger().error('state became non-finite; stopping the simulation')
            self.finished = self.failed = True
            return
        self.k += 1
        self._publish()
        if self.end_ns is not None and self.t_ns >= self.end_ns:
            self.get_logger().info(f'reached duration at t = {self.t_ns / NS_PER_S:g} s: stopping')
            self.finished = True

    def _read_torque(self, data: bytes):
        stamp, tau, why = pivot_sample(data, 'effort', self.torque_limit)
        if why is None and stamp > self.t_ns:
            why = (
                f'stamped t = {stamp / NS_PER_S:.9g} s, ahead of the plant at '
                f't = {self.t_ns / NS_PER_S:.9g} s'
            )
        return stamp, tau, why

    def _on_torque(self, stamp: int, tau: float) -> None:
        if not self.started or self.finished:
            return
        if self.mode == 'realtime':
            self.loop.answered(stamp // self.dt_ns, self.k, self._wall_ns())
            if not self.held.offer(stamp, tau, self.t_ns):
                self.torque_in.tally.add('stale')
            return
        if not self.lockstep.steps_on(stamp, self.t_ns):
            return  # a torque for a step we are not at (an older one, after a stall)
        self.held.tau = tau
        if self.stalled:
            self.state.set(PlantState.RUNNING, 'applied torque is back: lockstep resumed')
        self._advance(tau)

    def _follow_torque(self) -> None:
        """Drop a held torque older than ``torque_timeout`` to zero (realtime).

        The state then says whether applied torque comes (``pacing.HeldTorque.follow``).
        """
        change = self.held.follow(self.t_ns, self.state.state)
        if change is not None:
            self.state.set(change.state, change.detail)

    def _realtime_tick(self) -> None:
        if not self.started or self.finished:
            return
        tick = self.pacer.tick(self._wall_ns(), self.k)
        if tick.catch_up_ns:
            # (the loop was open meanwhile: the rod ran on the held torque)
            count_lag(self.catch_ups, tick.catch_up_ns, 'caught up over {} ms')
        if tick.skipped_ns:
            # A suspended process: catching up would flood the graph with old samples.
            self._log.warn(
                'skip',
                f'{tick.skipped_ns / NS_PER_S:.3f} s behind the wall clock: sim time '
                f'skips ahead ({self.skipped_ns / NS_PER_S:.3f} s in all)',
            )
        for _ in range(tick.steps):
            self._follow_torque()
            self._advance(self.tau)
            if self.finished:
                return

    def _readers_matched(self) -> bool:
        """Tell whether every compatible subscriber on encoder and /clock has matched.

        Every one the graph shows: a sample published before a reader matched is lost
        for it (volatile), and in lockstep a lost step-0 sample would stall the loop.
        Waits at most ``MATCH_WAIT_S`` (a reader the graph shows may never match), then
        starts anyway with a warning naming what did not match.
        """
        unmatched = []
        for pub, type_name in (
            (self.encoder_pub, 'sensor_msgs/msg/JointState'),
            (self.clock_pub, 'rosgraph_msgs/msg/Clock'),
        ):
            readers = [
                i
                for i in self.get_subscriptions_info_by_topic(pub.topic_name)
                if i.topic_type == type_name and compatible(pub.qos_profile, i.qos_profile)
            ]
            if pub.get_subscription_count() < len(readers):
                unmatched.append(
                    f'{pub.topic_name} ({pub.get_subscription_count()} of {len(readers)} readers)'
                )
        if not unmatched:
            return True
        if self._match_wait_since is None:
            self._match_wait_since = self.wall.now()
        waited = (self.wall.now() - self._match_wait_since).nanoseconds / NS_PER_S
        if waited < MATCH_WAIT_S:
            return False
        self.get_logger().warning(
            f'starting although not every reader matched within {MATCH_WAIT_S:g} s: '
            f'{", ".join(unmatched)}; their first samples may be lost'
        )
        return True

    def _start(self) -> None:
        self.started = True
        self.pacer.start(self._wall_ns())
        self.state.set(PlantState.RUNNING, f'starting the simulation ({self.mode})')
        self._publish()

    def _supervise(self) -> None:
        if self.finished:
            return
        if not self.started:
            if self.paused:
                return
            if self.mode == 'lockstep' and (
                self.count_publishers('applied_torque') == 0 or not self._readers_matched()
            ):
                return
            self._start()
            return
        if self.mode != 'lockstep':
            self._judge_rate()
            return
        change = self.lockstep.supervise(time.monotonic(), self.t_ns, self.state.state)
        if change is not None:
            self.state.set(change.state, change.detail)
        if self.stalled:
            # One step per supervision tick: sim time keeps moving, so the motor's
            # watchdog trips and the loop can run on its zero-torque answers.
            self._advance(0.0)

    def finish(self, executor) -> None:
        """Say how the realtime loop went, and let the readers acknowledge the last samples.

        Called before exiting (a reliable writer destroyed at once may take the last
        samples with it).
        """
        self.finished = True  # no more steps while the others drain
        if self.loop is not None and self.loop.published:
            f = LoopStats.figures(self.loop.snapshot())
            self.diagnostics.publish()  # the final figures, for whoever measures
            self.get_logger().info(
                f'realtime loop: {f["samples"]} samples, {100 * f["late_fraction"]:.1f} % '
                f'late; sensor to actuator p50 {f.get("p50_us", math.nan):.0f} us, p99 '
                f'{f.get("p99_us", math.nan):.0f} us, max {f.get("max_us", math.nan):.0f} us'
            )
        for pub in (self.encoder_pub, self.clock_pub):
            pub.wait_for_all_acked(Duration(seconds=1.0))


def main(args=None):
    """Run the plant node until shutdown (or its ``duration``)."""
    return node_main(PlantNode, args)


if __name__ == '__main__':
    main()
