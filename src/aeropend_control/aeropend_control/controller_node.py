"""What every aeropend controller node shares: rig, encoder/reference pairing, rate, output.

A controller computes at its own sample rate (``rate_hz``) and publishes a torque command
for *every* encoder sample, holding its last output in between (a zero-order hold), so a
lockstep plant running faster than the controller still gets an answer each step.

At a sample instant it pairs the encoder sample with the reference sample of the same
stamp (the reference node publishes one per /clock tick), whichever arrives last, and
handles encoder samples strictly in stamp order: the result never depends on message
races, which keeps lockstep runs bit-identical and replays exact.

Runtime swap: with ``output_topic`` set to ``<name>/torque_command``, a selector node
forwards one controller's command to ``torque_command``. Each controller then listens to
that forwarded command and, with ``bumpless`` on, steers its own state so that its last
output equals what really drove the plant (``track``): a no-op while it is the active one,
output tracking while it is not, so at a switch the torque continues without a jump. The
command for the previous sample is awaited by stamp like the reference, so swaps stay
deterministic too.

Time going backwards (a restarted plant, a looping replay): each input stream has one
writer and arrives in order, so a stamp older than that stream's newest means a new
timeline. On the encoder it starts the controller over from its initial state (as tf2
clears its buffer on a jump back in time), and is logged; on the reference or the
forwarded command it drops what is stored from the old timeline.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

from rclpy.node import Node
from sensor_msgs.msg import JointState

from aeropend_msgs_util.messages import NS_PER_S, joint_state, stamp_ns
from aeropend_msgs_util.params import Spec, ValidatedParameters
from aeropend_msgs_util.qos import CONTROL_QOS

from aeropend_plant.rig_params import declare_rig


#: encoder samples ahead of the awaited forwarded command after which it is given up
STALE_SAMPLES = 100


class ControllerNode(ValidatedParameters, Node):
    """Subclasses declare their own specs, then call ``start()``, and define ``compute``."""

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self.rig = declare_rig(self)
        p = self.declare_validated([
            Spec('rate_hz', 1000.0, 'controller sample rate [Hz]', min=1.0, max=10000.0,
                 read_only=True),
            Spec('output_topic', 'torque_command', 'where the command goes; '
                 '<name>/torque_command when a selector forwards it', read_only=True),
            Spec('bumpless', True, 'while another controller drives the plant, track the '
                 'forwarded torque_command so that a switch causes no jump'),
        ])
        self.swappable = (self.resolve_topic_name(p['output_topic'])
                          != self.resolve_topic_name('torque_command'))
        self.dt_ns = int(round(NS_PER_S / p['rate_hz']))
        self.dt = self.dt_ns / NS_PER_S
        self.next_sample_ns = 0
        self.last_encoder_ns = -1
        self.pending: deque[tuple[int, float]] = deque()  # encoder samples awaiting inputs
        self.references: dict[int, float] = {}            # reference samples by stamp
        self.reference_stamps: list[int] = []
        self.tau = 0.0
        self.torque_pub = None
        self.last_compute_ns: int | None = None
        self.last_theta = 0.0
        self.forwarded: dict[int, float] = {}   # stamp -> torque the selector forwarded
        self.newest_forwarded_ns = -1

    def start(self) -> None:
        self.torque_pub = self.create_publisher(
            JointState, self.get_parameter('output_topic').value, CONTROL_QOS)
        self.create_subscription(JointState, 'encoder', self._on_encoder, CONTROL_QOS)
        self.create_subscription(JointState, 'reference', self._on_reference, CONTROL_QOS)
        if self.swappable:
            self.create_subscription(JointState, 'torque_command', self._on_forwarded,
                                     CONTROL_QOS)

    def compute(self, t_ns: int, theta: float, r: float) -> float:
        """Torque command at a sample instant."""
        raise NotImplementedError

    def track(self, tau_applied: float) -> None:
        """Make the last output equal ``tau_applied`` (bumpless transfer)."""
        raise NotImplementedError

    def reset(self) -> None:
        """Back to the initial state (time went backwards)."""
        self.controller.reset()

    def _on_forwarded(self, msg: JointState) -> None:
        if msg.effort and math.isfinite(msg.effort[0]):
            ns = stamp_ns(msg)
            if ns < self.newest_forwarded_ns:
                self.forwarded.clear()   # the old timeline's
            self.newest_forwarded_ns = ns
            self.forwarded[ns] = float(msg.effort[0])
            self._drain()

    def _on_encoder(self, msg: JointState) -> None:
        ns = stamp_ns(msg)
        if ns == self.last_encoder_ns:
            return  # duplicate
        if not msg.position or not math.isfinite(msg.position[0]):
            self.get_logger().error('encoder sample without a finite position: ignored '
                                    '(the motor watchdog takes over)',
                                    throttle_duration_sec=1.0)
            return
        if ns < self.last_encoder_ns:
            self._start_over(ns)
        self.last_encoder_ns = ns
        self.pending.append((ns, float(msg.position[0])))
        self._drain()

    def _on_reference(self, msg: JointState) -> None:
        if not msg.position or not math.isfinite(msg.position[0]):
            self.get_logger().error('reference without a finite position: ignored',
                                    throttle_duration_sec=1.0)
            return
        ns = stamp_ns(msg)
        if self.reference_stamps and ns < self.reference_stamps[-1]:
            self.references.clear()   # the old timeline's
            self.reference_stamps.clear()
        if ns not in self.references:
            bisect.insort(self.reference_stamps, ns)
        self.references[ns] = float(msg.position[0])
        self._drain()

    def _start_over(self, ns: int) -> None:
        self.get_logger().warning(
            f'encoder time jumped back from {self.last_encoder_ns / NS_PER_S:g} s to '
            f'{ns / NS_PER_S:g} s (a restarted plant or a looping replay): controller reset')
        self.pending.clear()
        self.forwarded.clear()
        # References stamped after the jump are the old timeline's (the new one's come
        # with or after its encoder samples); kept ones at or before it are overwritten.
        i = bisect.bisect_right(self.reference_stamps, ns)
        for stamp in self.reference_stamps[i:]:
            del self.references[stamp]
        del self.reference_stamps[i:]
        self.next_sample_ns = 0
        self.last_compute_ns = None
        self.tau = 0.0
        self.last_theta = 0.0
        self.reset()

    def _reference_at(self, ns: int) -> float | None:
        """The reference sample of stamp ``ns``; if that one is missing but a later one
        has come (so it was lost), the newest before ``ns``, or with none before (the very
        first was lost) the next one if it is within a controller period: one lost sample
        must not silence the controller."""
        if ns in self.references:
            return self.references[ns]
        stamps = self.reference_stamps
        if not stamps or stamps[-1] < ns:
            return None  # not arrived yet
        i = bisect.bisect_right(stamps, ns)
        if i:
            return self.references[stamps[i - 1]]
        return self.references[stamps[0]] if stamps[0] - ns <= self.dt_ns else None

    def _drain(self) -> None:
        """Handle the pending encoder samples in stamp order, as far as their inputs are in."""
        while self.pending:
            ns, theta = self.pending[0]
            if ns < self.next_sample_ns:
                self.pending.popleft()
                self._publish(ns)  # between samples: hold
                continue
            r = self._reference_at(ns)
            if r is None:
                return  # the reference for this instant has not arrived yet
            bumpless = self.swappable and self.get_parameter('bumpless').value
            if bumpless and self.last_compute_ns is not None:
                applied = self.forwarded.get(self.last_compute_ns)
                if applied is None:
                    # Give up waiting only when it cannot come: a later forwarded stamp
                    # (one writer, delivered in order) or the plant far ahead of us (it
                    # steps on zero torque once the active controller is dead). A couple of
                    # encoder samples ahead is only message reordering: keep waiting.
                    # (Stamps beyond our newest encoder sample may be the old timeline's,
                    # in flight across a jump back: they prove nothing.)
                    if len(self.pending) <= STALE_SAMPLES and not any(
                            self.last_compute_ns < s <= self.last_encoder_ns
                            for s in self.forwarded):
                        return  # what drove the plant at our last sample is on its way
                elif applied != self.tau:  # the selector forwards floats exactly
                    self.track(applied)
            self.pending.popleft()
            self._compute(ns, theta, r)
            self._prune(ns)

    def _prune(self, ns: int) -> None:
        for stamp in [s for s in self.forwarded if s < ns]:
            del self.forwarded[stamp]
        # keep the newest reference at or before ns: it may stand in for a lost one
        i = bisect.bisect_right(self.reference_stamps, ns) - 1
        for stamp in self.reference_stamps[:max(i, 0)]:
            del self.references[stamp]
        del self.reference_stamps[:max(i, 0)]

    def _compute(self, ns: int, theta: float, r: float) -> None:
        tau = self.compute(ns, theta, r)
        if not math.isfinite(tau):
            self.get_logger().error(f'controller produced {tau} at t = {ns / NS_PER_S:g} s: '
                                    f'no command sent (the motor watchdog takes over)')
            return
        self.last_compute_ns, self.last_theta = ns, theta
        self.tau = tau
        while self.next_sample_ns <= ns:
            self.next_sample_ns += self.dt_ns
        self._publish(ns)

    def _publish(self, ns: int) -> None:
        self.torque_pub.publish(joint_state(ns, effort=[self.tau]))
