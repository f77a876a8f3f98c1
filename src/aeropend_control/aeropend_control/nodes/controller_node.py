"""What every aeropend controller node shares: rig, inputs, timing mode, output.

A controller computes at its own sample rate (``rate_hz``) and publishes a torque command
for every encoder sample it answers, holding its last output in between (a zero-order
hold), so a plant running faster than the controller still gets an answer each step.

Timing (``mode``, as the plant's):

- ``realtime`` (default; by hand): an encoder sample is answered at once, with the newest
  reference at or before it (sample and hold, as a real controller reads its setpoint;
  the oldest one kept if all came later). If newer encoder samples are already waiting
  when one is taken, only the newest is answered; the others are counted as dropped
  (answering them would only delay the one that matters). Nothing waits on anything.
- ``lockstep`` (scenarios, tests): the encoder sample is paired with the reference sample
  of the same stamp, whichever arrives last, and samples are handled strictly in stamp
  order: the result never depends on message races, so runs are bit-identical and
  replays exact. A lost reference sample is stood in for by the newest one before it (or,
  for the very first, by the next one within a controller period).

Runtime swap: with ``output_topic`` set to ``<name>/torque_command``, a selector node
forwards one controller's command to ``torque_command``. Each controller then listens to
that forwarded command and, with ``bumpless`` on, steers its own state so that its last
output equals what really drove the plant (``track``): a no-op while it is the active one,
output tracking while it is not, so at a switch the torque continues without a jump. (In
realtime the newest forwarded command is tracked, whichever sample it answered: each
controller drops its own late samples.)

Anti-windup (``anti_windup``, on by default where ``compute`` uses it: hinf, switched):
while this controller drives the plant, it also listens to ``applied_torque``; when the torque the
rod really got for one of its samples fell short of the command by more than
``windup_tolerance`` for ``windup.WINDUP_SAMPLES`` samples in a row (the motor saturated, its
watchdog held it off, or the loop stalled and the plant stepped unpowered), the next
sample is computed ``limited`` in that direction: the controller does not integrate an
error its actuator cannot act on (conditional integration, see
``hinf.DiscreteController.step`` and ``switched.SwitchedController``).
In lockstep the applied torque (and the forwarded command) of the last sample is awaited
by stamp, so this stays deterministic; in realtime the newest one at or before it is
used.

Inputs are guarded (``aeropend_msgs_util.runtime.inputs``): one writer each; the encoder's
``pivot`` position finite, a count of the rod (``turns.ENCODER_LIMIT``) and moving at
most ``max_speed``, read in whole turns from the reference (``turns``: a rod that spun
past two turns is followed, not locked out); a reference within ``plausible.REFERENCE_LIMIT``;
torques within ten times what the motors give; stamps in line (a new timeline, a
restarted plant or a looping replay, is followed once the clock or a few samples confirm
it, and then the controller starts over from its initial state, as tf2 clears its buffer
on a jump back in time). Every queue is bounded; what overflows is
counted and said.

The bookkeeping of stamps is ROS-free, in ``aeropend_control.sampling`` (pairing, sample
and hold, the sample grid), ``bumpless`` (who drove the plant) and ``windup`` (the
shortfall); this class wires them to the inputs, the log and the publisher.
"""

from __future__ import annotations

import math
import time
from collections import deque

from rclpy.node import Node
from sensor_msgs.msg import JointState

from aeropend_msgs_util.plausible import REFERENCE_LIMIT, SpeedCheck, pivot_sample
from aeropend_msgs_util.runtime.inputs import (
    GuardedInput,
    corroborate,
    follow_sim_time,
    newest_stamps,
)
from aeropend_msgs_util.runtime.messages import NS_PER_S, JointSample
from aeropend_msgs_util.runtime.params import Spec, ValidatedParameters
from aeropend_msgs_util.runtime.qos import CONTROL_QOS
from aeropend_msgs_util.runtime.status import OK, WARN, Diagnostics, StateLog, Throttle
from aeropend_plant.motor import plausible_torque_limit
from aeropend_plant.nodes.rig_params import declare_rig

from ..bumpless import Driver, forwarded_lockstep, who_drove
from ..sampling import Arrival, References, SampleGrid, forget_before, newest_at_or_before
from ..turns import ANGLE_LIMIT, ENCODER_LIMIT, TurnFrame
from ..windup import ShortfallDetector, applied_lockstep, applied_realtime

#: encoder samples waiting for their inputs at most (lockstep), and stored stamps per input
MAX_QUEUE = 1000
#: (plausible.REFERENCE_LIMIT: a reference beyond two turns either way is no setpoint of
#: this rod; the encoder's multi-turn angle is read in a frame of whole turns, see ``turns``)
#: realtime: sim seconds without an applied torque after which the rod is taken as
#: unpowered (the plant's default torque_timeout)
STALL_S = 0.1
STALL_NS = int(STALL_S * NS_PER_S)
#: realtime: no new reference for this long [sim s] is said (the newest one is held)
REFERENCE_SILENT_NS = int(0.5 * NS_PER_S)
HOLDING = 'holding the last reference'


class ControllerNode(ValidatedParameters, Node):
    """Subclasses declare their own specs, then call ``start()``, and define ``compute``."""

    #: the default of ``anti_windup``: on where ``compute`` acts on ``self.limited``
    ANTI_WINDUP = False

    def __init__(self, node_name: str, **kwargs):
        super().__init__(node_name, **kwargs)
        self.rig = declare_rig(self)
        p = self.declare_validated(
            [
                Spec(
                    'mode',
                    'realtime',
                    'realtime: answer each encoder sample at once with '
                    'the newest reference; lockstep: pair encoder and reference by stamp',
                    choices=('realtime', 'lockstep'),
                    read_only=True,
                ),
                Spec(
                    'rate_hz',
                    1000.0,
                    'controller sample rate [Hz]',
                    min=1.0,
                    max=10000.0,
                    read_only=True,
                ),
                Spec(
                    'output_topic',
                    'torque_command',
                    'where the command goes; <name>/torque_command when a selector forwards it',
                    read_only=True,
                ),
                Spec(
                    'bumpless',
                    True,
                    'while another controller drives the plant, track the '
                    'forwarded torque_command so that a switch causes no jump',
                ),
                Spec(
                    'anti_windup',
                    self.ANTI_WINDUP,
                    'do not integrate further into the limit '
                    'while the applied torque falls short of the command (saturation, motors '
                    'off, a stall)',
                    read_only=True,
                ),
                Spec(
                    'windup_tolerance',
                    0.01,
                    'shortfall of the applied torque [N m] above '
                    "which anti-windup acts (above the motors' dead band near 0 V)",
                    min=0.0,
                    max=100.0,
                ),
                Spec(
                    'max_speed',
                    100.0,
                    'fastest plausible rod [rad/s]: an encoder sample implying more is refused',
                    min=0.1,
                    max=1e5,
                ),
                Spec(
                    'deadline',
                    0.01,
                    'realtime: an encoder sample older than this [s] on '
                    'arrival is dropped if a newer one is already waiting',
                    min=1e-4,
                    max=10.0,
                    read_only=True,
                ),
            ]
        )
        self.realtime = p['mode'] == 'realtime'
        self.swappable = self.resolve_topic_name(p['output_topic']) != self.resolve_topic_name(
            'torque_command'
        )
        self.dt_ns = int(round(NS_PER_S / p['rate_hz']))
        self.dt = self.dt_ns / NS_PER_S
        self.shortfall = ShortfallDetector(p['windup_tolerance'])  # (anti-windup)
        self._read_parameters(p)
        self.torque_limit = plausible_torque_limit(self.rig)
        self.speed = SpeedCheck(p['max_speed'])
        self.frame = TurnFrame()
        self.grid = SampleGrid(self.dt_ns)  # the controller's own sample instants
        self.last_encoder_ns = -1
        self.pending: deque[tuple[int, float]] = deque()  # encoder samples awaiting inputs
        self.references = References(MAX_QUEUE)  # reference samples by stamp
        self.tau = 0.0
        self.torque_pub = None
        self.last_compute_ns: int | None = None
        self.first_compute_ns: int | None = None  # of this timeline
        self.last_theta = 0.0
        self.forwarded: dict[int, float] = {}  # stamp -> torque the selector forwarded
        self.applied: dict[int, float] = {}  # stamp -> torque the rod got (anti-windup)
        self.commanded: dict[int, float] = {}  # stamp -> our command (computed or held)
        self.answered = 0
        self.conditioned = 0  # samples anti-windup acted on
        self.limited = 0  # +1/-1: the rod got less/more than our last command (anti-windup)
        self.unpowered = False  # realtime: no applied torque at all for STALL_S
        self.overflow = 0
        self._waiting_since: float | None = None
        self.state = StateLog.of(
            self,
            'waiting for the first encoder sample',
            warn_states=('waiting for the first reference', HOLDING),
        )
        self._log = Throttle(self.get_logger())

    def _read_parameters(self, p) -> None:
        self.bumpless = self.swappable and p['bumpless']
        self.anti_windup = p['anti_windup']
        self.shortfall.tolerance = p['windup_tolerance']

    def on_change(self, changed):
        """Apply accepted changes: ``bumpless``, ``windup_tolerance``, ``max_speed``."""
        self._read_parameters(self.parameter_values())
        if 'max_speed' in changed:
            self.speed.max_speed = float(changed['max_speed'])

    def start(self) -> None:
        """Create the publisher and the inputs (after the subclass has its controller)."""
        self.torque_pub = self.create_publisher(
            JointState, self.get_parameter('output_topic').value, CONTROL_QOS
        )
        self._command = JointSample(field='effort')
        # The controller's sim time is its newest encoder sample: it needs no /clock.
        self.set_sim_time = follow_sim_time(self)
        self.encoder_in = GuardedInput(
            self,
            JointState,
            'encoder',
            CONTROL_QOS,
            read=self._read_encoder,
            on_sample=self._on_encoder,
            on_new_timeline=self._start_over,
            on_retract=self._retract,
            deadline_s=self.get_parameter('deadline').value if self.realtime else None,
        )
        self.reference_in = GuardedInput(
            self,
            JointState,
            'reference',
            CONTROL_QOS,
            read=lambda d: pivot_sample(d, 'position', REFERENCE_LIMIT),
            on_sample=self._on_reference,
            on_new_timeline=self._new_reference_timeline,
        )
        # Encoder and reference follow the plant's clock: each corroborates the other's
        # jumps; the torques (answers to the encoder) are judged against the encoder.
        corroborate(self.encoder_in, self.reference_in)
        self.inputs = [self.encoder_in, self.reference_in]
        self.forwarded_in = self.applied_in = None
        # (before the first encoder sample a torque jump is held: nothing corroborates it)
        torque = dict(
            read=lambda d: pivot_sample(d, 'effort', self.torque_limit),
            clock_ns=newest_stamps(self.encoder_in),
        )
        if self.swappable:
            self.forwarded_in = GuardedInput(
                self,
                JointState,
                'torque_command',
                CONTROL_QOS,
                on_sample=lambda ns, tau: self._on_torque(self.forwarded, ns, tau),
                on_new_timeline=lambda ns: self.forwarded.clear(),
                name='forwarded command',
                **torque,
            )
            self.inputs.append(self.forwarded_in)
        if self.get_parameter('anti_windup').value:
            self.applied_in = GuardedInput(
                self,
                JointState,
                'applied_torque',
                CONTROL_QOS,
                on_sample=lambda ns, tau: self._on_torque(self.applied, ns, tau),
                ordered=False,
                **torque,
            )
            self.inputs.append(self.applied_in)
        self.encoder_in.peers = self.encoder_in.peers + self.inputs[2:]  # (rechecked only)
        self.diagnostics = Diagnostics(
            self,
            self._diagnostic_values,
            level=lambda: OK if self.answered else WARN,
            message=lambda: self.state.state,
        )

    def _diagnostic_values(self) -> dict:
        out = {
            'mode': 'realtime' if self.realtime else 'lockstep',
            'answered': self.answered,
            'anti-windup acted': self.conditioned,
            'queue overflow': self.overflow,
            'pending': len(self.pending),
        }
        if self.frame.moves:
            out['turns followed'] = self.frame.moves
        for i in self.inputs:
            out.update(i.counters())
        return out

    def compute(self, t_ns: int, theta: float, r: float) -> float:
        """Torque command at a sample instant."""
        raise NotImplementedError

    def track(self, tau_applied: float) -> None:
        """Make the last output equal ``tau_applied`` (bumpless transfer, anti-windup)."""
        raise NotImplementedError

    def reset(self) -> None:
        """Back to the initial state (time went backwards)."""
        self.controller.reset()

    # -- inputs ---------------------------------------------------------------------------
    def _on_torque(self, store: dict, ns: int, tau: float) -> None:
        store[ns] = tau
        if len(store) > MAX_QUEUE:
            del store[min(store)]
        if not self.realtime:
            self._drain()

    def _read_encoder(self, data: bytes):
        stamp, theta, why = pivot_sample(data, 'position', ENCODER_LIMIT)
        if why is None:
            why = self.speed.reason(stamp, theta)
        return stamp, theta, why

    def _on_encoder(self, ns: int, theta: float) -> None:
        self.speed.accept(ns, theta)
        self.last_encoder_ns = ns
        self.set_sim_time(ns)
        if self.realtime:
            self._answer(ns, theta)
            return
        if len(self.pending) >= MAX_QUEUE:
            self.pending.popleft()
            self.overflow += 1
            self._log.warn(
                'overflow',
                f'{MAX_QUEUE} encoder samples waiting for their '
                f'inputs: dropping the oldest ({self.overflow} so far)',
            )
        self.pending.append((ns, theta))
        self._drain()

    def _on_reference(self, ns: int, r: float) -> None:
        self.references.add(ns, r)
        if not self.realtime:
            self._drain()
        elif self.state.state == HOLDING:
            self.state.set('commanding', f'references are back at t = {ns / NS_PER_S:g} s')

    def _retract(self, ns: int) -> None:
        # a lone early encoder sample: unanswered yet (lockstep), it is dropped; answered
        # (realtime), the next real sample falls within its period and is held over
        for i, (stamp, _) in enumerate(self.pending):
            if stamp == ns:
                del self.pending[i]
                break

    def _new_reference_timeline(self, ns: int) -> None:
        self.references.clear()  # the old timeline's

    def _start_over(self, ns: int) -> None:
        self.pending.clear()
        self.forwarded.clear()
        self.applied.clear()
        self.commanded.clear()
        # References stamped after the jump are the old timeline's (the new one's come
        # with or after its encoder samples); kept ones at or before it are overwritten.
        self.references.drop_after(ns)
        self.grid.reset()
        self.last_compute_ns = self.first_compute_ns = None
        self.last_encoder_ns = -1
        self.tau = 0.0
        self.limited = 0
        self.shortfall.reset()
        self.last_theta = 0.0
        self.speed.reset()
        self.frame.reset()
        self.reset()

    # -- conditioning -------------------------------------------------------------------
    def _warn_no_applied(self) -> None:
        self._log.warn(
            'no applied',
            'no applied_torque has come yet: not '
            'integrating further into the limit (anti_windup:=false '
            'where the actuator publishes none)',
        )

    def _applied_now(self) -> tuple[int, float] | None:
        """Realtime: return (stamp, torque) the rod got at or before our last sample.

        See ``windup.applied_realtime``; says so once when none came yet at all.
        """
        now = applied_realtime(self.applied, self.last_compute_ns, self.first_compute_ns, STALL_NS)
        self.unpowered = now.unpowered
        if now.unpowered and now.none_came and not self.applied_in.admitted:
            self._warn_no_applied()
        return now.sample

    def _forwarded_now(self) -> tuple[int, float] | None:
        """Realtime: return (stamp, torque) of the newest forwarded command by our last sample.

        Ours if it is one of our commands (computed or held: ``commanded``); otherwise
        another controller's, though we may not have answered that sample at all: each
        controller drops its own late encoder samples (why: docs/notes/node-cores.md,
        issue 26).
        """
        if not self.forwarded:  # (not swappable: nothing to walk through)
            return None
        return newest_at_or_before(self.forwarded, self.last_compute_ns)

    def _condition(
        self, forwarded: tuple[int, float] | None, applied: tuple[int, float] | None
    ) -> None:
        """Apply bumpless transfer, then anti-windup, before a new sample (see the module).

        Each argument is (stamp, torque) for one of our samples: what the selector
        forwarded, what the rod got.
        """
        self.limited = 0
        driver = who_drove(
            forwarded, self.commanded, swappable=self.swappable, unpowered=self.unpowered
        )
        if driver is Driver.OTHER and self.bumpless:
            self.track(forwarded[1])  # (the selector forwards floats exactly)
        if not driver.windup_is_ours:
            return  # another controller's windup, or not known whose
        if not self.anti_windup or applied is None or applied[0] not in self.commanded:
            return
        direction = self.shortfall.update(self.commanded[applied[0]], applied[1])
        if direction:
            self.conditioned += 1
            self.limited = direction

    def _drain(self) -> None:
        """Lockstep: handle the pending encoder samples in stamp order, while inputs are in."""
        while self.pending:
            ns, theta = self.pending[0]
            if not self.grid.due(ns):
                self.pending.popleft()
                self._hold(ns)
                continue
            r = self.references.paired(ns, self.dt_ns)
            oldest = self.references.oldest
            if (
                r is None
                and oldest is not None
                and oldest > ns
                and not self.reference_in.timeline.held
            ):
                # The references (one writer, in order) are past this sample and none is
                # at or before it: it has none and never will (a stray encoder sample
                # stamped before the graph's stream): left unanswered, not waited for.
                # (Unless a new timeline of them is being confirmed: it may have one.)
                self.pending.popleft()
                self.encoder_in.tally.add('unanswered (no reference)')
                continue
            if r is None:
                self._waiting_for_reference()
                return  # the reference for this instant has not arrived yet
            forwarded = applied = None
            last = self.last_compute_ns
            if last is not None:
                if self.swappable and (self.bumpless or self.anti_windup):
                    awaited = forwarded_lockstep(
                        self.forwarded, last, self.last_encoder_ns, len(self.pending), self.dt_ns
                    )
                    if awaited.arrival is Arrival.ON_ITS_WAY:
                        return  # what drove the plant at our last sample is on its way
                    forwarded = awaited.sample(last)
                if self.anti_windup:
                    awaited = applied_lockstep(
                        self.applied,
                        last,
                        self.last_encoder_ns,
                        len(self.pending),
                        motor_in_graph=self.applied_in.sub.get_publisher_count() > 0,
                        motor_answered=bool(self.applied_in.admitted),
                    )
                    if awaited.arrival is Arrival.ON_ITS_WAY:
                        return
                    applied = awaited.sample(last)
            self.pending.popleft()
            self._condition(forwarded, applied)
            self._compute(ns, theta, r)
            self._prune(ns)

    def _answer(self, ns: int, theta: float) -> None:
        """Realtime: answer this sample now, with whatever inputs are in."""
        if not self.grid.due(ns):
            self._hold(ns)
            return
        r = self.references.held(ns)
        if r is None:
            self.encoder_in.tally.add('unanswered (no reference yet)')
            self._waiting_for_reference()
            return
        newest = self.references.newest
        if ns - newest > REFERENCE_SILENT_NS and self.answered:
            self.state.set(HOLDING, f'r = {r:g} rad: none since t = {newest / NS_PER_S:g} s')
        if self.last_compute_ns is not None:
            self._condition(
                self._forwarded_now(), self._applied_now() if self.anti_windup else None
            )
        self._compute(ns, theta, r)
        self._prune(ns)

    def _waiting_for_reference(self) -> None:
        # (said once it lasts: the first encoder sample may simply come before its pair)
        if self.answered:
            return
        now = time.monotonic()
        if self._waiting_since is None:
            self._waiting_since = now
        elif now - self._waiting_since > 0.5:
            self.state.set(
                'waiting for the first reference',
                f'encoder samples are coming but no reference on '
                f'{self.reference_in.name}: no command until one does',
            )

    def _prune(self, ns: int) -> None:
        # keep what the newest sample may still be compared with (realtime: a few back)
        keep = ns - (STALL_NS if self.realtime else 0)
        forget_before((self.forwarded, self.applied, self.commanded), keep)
        # keep the newest reference at or before ns: it may stand in for a lost one
        self.references.keep_from(ns)

    def _compute(self, ns: int, theta: float, r: float) -> None:
        theta = self._in_frame(ns, theta, r)
        tau = self.compute(ns, theta, r)
        if not math.isfinite(tau):
            self._log.warn(
                'nonfinite',
                f'controller produced {tau} at t = '
                f'{ns / NS_PER_S:g} s: no command sent (the motor watchdog takes '
                f'over)',
            )
            return
        self.last_compute_ns, self.last_theta = ns, theta
        if self.first_compute_ns is None:
            self.first_compute_ns = ns
        self.tau = self.commanded[ns] = tau
        self.grid.computed(ns)  # the next instant of the controller's own grid
        self._publish(ns)
        if not self.answered:
            self.state.set('commanding', f'first command at t = {ns / NS_PER_S:g} s')
        self.answered += 1

    def _in_frame(self, ns: int, theta: float, r: float) -> float:
        """Return the encoder angle in whole turns from the reference (``turns``).

        Where the frame moves, the controller starts over: its state held the old
        frame's error.
        """
        local, moved = self.frame.local(theta, r)
        if moved:
            self.get_logger().warning(
                f'the rod is at {theta:.6g} rad, more than {ANGLE_LIMIT:.4g} rad from the '
                f'reference {r:g} at t = {ns / NS_PER_S:g} s: following it '
                f'{self.frame.turns:+d} turns over (it reads {local:.6g} rad), starting over '
                f'({self.frame.moves} times so far)'
            )
            self.limited = 0
            self.shortfall.reset()
            self.reset()
        return local

    def _hold(self, ns: int) -> None:
        """Between samples: publish the last output again.

        It is a command of ours too, so that its forwarded copy is known for ours.
        """
        self.commanded[ns] = self.tau
        self._publish(ns)

    def _publish(self, ns: int) -> None:
        self.torque_pub.publish(self._command.fill(ns, self.tau))
