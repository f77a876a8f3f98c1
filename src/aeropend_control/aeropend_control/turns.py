"""Whole turns of the rod: the frame a controller reads the encoder angle in (ROS-free).

The rod turns freely on its pivot, and its encoder counts turns: an incremental (quadrature)
encoder, as on both papers' rigs, counts ticks from where it was powered up, without a
bound of its own (the plant node reports the same multi-turn angle). So a rod that spun
reads, say, 50.27 rad, the same place of the rod as 50.27 - 16π; refusing such an angle
would lock the loop out of the plant for good (docs/notes/controllers.md).

The controller keeps its frame: the encoder angle minus a whole number of turns, zero
until the rod is more than ``ANGLE_LIMIT`` (two turns) from the reference in it. Then the
frame follows the rod: it moves by the whole turns that put the rod within half a turn of
the reference, and the controller starts over from its initial state there (its state
held the old frame's error, as it holds an old timeline's), which is said and counted. A
run whose rod stays within two turns of its reference is untouched, bit for bit.

What is refused stays refused: a value that is not finite, one beyond ``ENCODER_LIMIT``
(not a rod's count), and a jump no rod makes (``plausible.SpeedCheck``, on the encoder's
own, unreduced angle).
"""

from __future__ import annotations

import math

from aeropend_msgs_util.plausible import ENCODER_LIMIT

__all__ = ['ANGLE_LIMIT', 'ENCODER_LIMIT', 'TURN', 'TurnFrame']

#: one turn of the rod [rad]
TURN = 2.0 * math.pi
#: a rod more than this from the reference (two turns) moves the frame
ANGLE_LIMIT = 2.0 * TURN


class TurnFrame:
    """The whole turns subtracted from the encoder angle (see the module docstring)."""

    def __init__(self, limit: float = ANGLE_LIMIT) -> None:
        self.limit = float(limit)
        self.turns = 0
        self.moves = 0  # times the frame followed the rod

    def reset(self) -> None:
        """Back to the encoder's own frame (a new timeline: a restarted plant)."""
        self.turns = 0

    def local(self, theta: float, reference: float) -> tuple[float, bool]:
        """Return ``theta`` in the frame, moving the frame first if the rod is past the limit.

        Parameters
        ----------
        theta : float
            The encoder's multi-turn angle [rad].
        reference : float
            The reference the frame is judged against [rad].

        Returns
        -------
        tuple of (float, bool)
            The angle in the frame, and whether the frame moved to take it (the
            controller then starts over).
        """
        here = theta - TURN * self.turns if self.turns else theta
        if abs(here - reference) <= self.limit:
            return here, False
        self.turns = round((theta - reference) / TURN)
        self.moves += 1
        return theta - TURN * self.turns, True
