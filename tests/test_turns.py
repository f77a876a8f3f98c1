"""A rod past two revolutions is controlled again (issue 25, item 3): the controller reads
the encoder's multi-turn angle in whole turns from the reference (``turns``), where a
bound of ±4π refused the real rod for good."""

import math

import pytest

from aeropend_control.turns import TURN, TurnFrame
from aeropend_msgs_util.runtime.messages import joint_state
from aeropend_plant.model import Pendulum
from aeropend_plant.nodes.rig_params import DEFAULT_RIG
from aeropend_plant.rig import load_rig

from inprocess import ProbedHinf, spin_until

MS = 1_000_000


def test_the_frame_leaves_a_rod_within_two_turns_alone_bit_for_bit():
    frame = TurnFrame()
    for theta in (0.0, 0.3, math.pi, -3 * math.pi, 5 * math.pi - 1e-9):
        assert frame.local(theta, math.pi) == (theta, False)
    assert frame.moves == 0


def test_the_frame_follows_a_rod_past_two_turns_to_within_half_a_turn():
    frame = TurnFrame()
    theta = 4 * math.pi + math.pi + 4 * math.pi + 0.3  # 4.5 turns from the reference
    local, moved = frame.local(theta, math.pi)
    assert moved and frame.turns == 4 and local == pytest.approx(math.pi + 0.3, abs=1e-12)
    # it stays in that frame while the rod stays within two turns of the reference
    assert frame.local(theta + 3.0, math.pi) == (theta + 3.0 - 4 * TURN, False)
    frame.reset()
    assert frame.local(0.3, math.pi) == (0.3, False)


class _Loop(ProbedHinf):
    """A lockstep hinf node closing the loop over a probe that simulates the rod (the
    plant's model, the command applied as the torque for the next millisecond)."""

    def __init__(self, context, theta0, drive=lambda t: None, **over):
        super().__init__(context, **over)
        self.rod = Pendulum(load_rig(DEFAULT_RIG), theta=theta0)
        self.drive = drive  # t -> a torque that drives the rod in place of the command
        self.angles = []
        self.k = 0

    def run(self, seconds, r=math.pi):
        for _ in range(int(seconds * 1000)):
            self.k += 1
            ns = self.k * MS
            n = len(self.out)
            self.reference.publish(joint_state(ns, position=[r]))
            self.encoder.publish(joint_state(ns, position=[self.rod.theta]))
            # (without the frame, every sample past 4π is refused: no answer comes)
            spin_until(self.executor, lambda: len(self.out) > n, f'the answer at {ns} ns', 5)
            forced = self.drive(ns / 1e9)
            self.rod.advance(self.out[-1][1] if forced is None else forced, 1e-3)
            self.angles.append(self.rod.theta)

    def close(self):
        self.executor.shutdown()
        for n in (self.node, self.probe):
            n.destroy_node()


def _settled_at(loop, target, seconds=0.2, tol=0.05):
    tail = loop.angles[-int(seconds * 1000) :]
    return max(abs(a - target) for a in tail) < tol


@pytest.mark.parametrize(
    'theta0, settles_at, moves',
    [
        # past 4π but within two turns of the reference: controlled in the encoder's own
        # frame, as any count within two turns was (it unwinds to π)
        (4 * math.pi + 0.3, math.pi, 0),
        # more than two turns from it: the frame follows the rod (three turns), and it
        # is brought to the reference the short way
        (6 * math.pi + 0.3, 7 * math.pi, 1),
    ],
)
def test_a_rod_started_past_two_turns_is_brought_to_the_reference(
    context, theta0, settles_at, moves
):
    loop = _Loop(context, theta0=theta0)
    try:
        loop.run(4.0)
        assert _settled_at(loop, settles_at), loop.angles[-1]
        assert loop.node.frame.moves == moves
        assert loop.node.encoder_in.tally.total() == 0  # nothing refused
    finally:
        loop.close()


def test_a_rod_pushed_past_two_turns_is_controlled_again(context):
    # For its first second the rod is driven by 1.5 N m whatever the controller says (a
    # starved loop, a hand), which spins it well past two turns from the reference at
    # under 50 rad/s (the speed check's 100 rad/s never refuses it); then it is let go.
    # (the integral design: the published K takes over 8 s to bring a spinning rod back)
    loop = _Loop(
        context, theta0=math.pi, drive=lambda t: 1.5 if t <= 1.0 else None, design='integral'
    )
    try:
        loop.run(1.0)
        assert loop.angles[-1] - math.pi > 4 * math.pi  # past where it was refused
        loop.run(5.0)
        turns = round((loop.angles[-1] - math.pi) / TURN)
        assert turns >= 2 and _settled_at(loop, math.pi + turns * TURN), loop.angles[-1]
        assert loop.node.frame.moves >= 1
    finally:
        loop.close()
