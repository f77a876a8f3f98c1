"""Bumpless transfer: who drove the plant at a controller's last sample.

Behind a selector (runtime swap) each controller hears the command the selector forwarded
to the motor. Compared with what this controller commanded for the same stamp, it says
who drove the plant: this controller (then its anti-windup may act), another one (then it
tracks that command, so that a switch to it causes no jump, and its windup is not its
own), or nobody known. The controller node (``nodes/controller_node.py``) acts on the
answer; the bookkeeping is here without ROS (``tests/test_bumpless.py``).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping

from .sampling import NEVER, ON_ITS_WAY, Awaited

#: encoder samples (or controller periods of sim time) ahead of an awaited forwarded
#: command after which it is given up
STALE_SAMPLES = 100


class Driver(enum.Enum):
    """Who drove the plant at the controller's last sample."""

    #: this controller: the selector forwarded its command, or there is no selector
    US = 'this controller'
    #: another controller: the forwarded command is not ours (track it)
    OTHER = 'another controller'
    #: nobody: no torque reached the rod at all (realtime, behind a selector)
    NOBODY = 'nobody'
    #: not known: behind a selector, no forwarded command for that sample
    UNKNOWN = 'not known'

    @property
    def windup_is_ours(self) -> bool:
        """Whether a shortfall of the applied torque is this controller's to condition."""
        return self in (Driver.US, Driver.NOBODY)


def who_drove(
    forwarded: tuple[int, float] | None,
    commanded: Mapping[int, float],
    *,
    swappable: bool,
    unpowered: bool = False,
) -> Driver:
    """Who drove the plant, from the forwarded command of one of our samples.

    Parameters
    ----------
    forwarded : tuple of (int, float) or None
        ``(stamp, torque)`` the selector forwarded for one of our samples, or None.
    commanded : Mapping[int, float]
        Our commands (computed or held) by stamp.
    swappable : bool
        Whether a selector forwards our command (else we drive the motor directly).
    unpowered : bool
        Realtime: no torque at all has reached the rod for the stall time.

    Returns
    -------
    Driver
        ``OTHER`` if the forwarded torque differs from ours for its stamp (the selector
        forwards floats exactly); ``US`` if it is ours or there is no selector;
        ``NOBODY`` behind a selector with nothing forwarded while the rod is unpowered
        (no torque reached it: nobody drove it); ``UNKNOWN`` otherwise.
    """
    if forwarded is not None:
        return Driver.OTHER if forwarded[1] != commanded.get(forwarded[0]) else Driver.US
    if not swappable:
        return Driver.US
    return Driver.NOBODY if unpowered else Driver.UNKNOWN


def forwarded_lockstep(
    forwarded: Mapping[int, float],
    last_ns: int,
    newest_encoder_ns: int,
    pending: int,
    dt_ns: int,
) -> Awaited:
    """Lockstep: the forwarded command of our last sample.

    Parameters
    ----------
    forwarded : Mapping[int, float]
        The forwarded commands by stamp.
    last_ns : int
        Our last sample's stamp [ns].
    newest_encoder_ns : int
        The newest encoder sample's stamp [ns].
    pending : int
        Encoder samples waiting to be answered.
    dt_ns : int
        The controller's period [ns].

    Returns
    -------
    Awaited
        In, with the torque; ``NEVER`` if it cannot come any more (a later one came:
        one writer, in order; or the plant is far ahead: it steps on zero torque once
        the active controller is dead, or its stream went on after a gap, say from a
        stray encoder sample stamped long before it, whose answer no selector
        forwards); ``ON_ITS_WAY`` otherwise (a couple of encoder samples ahead is only
        message reordering).
    """
    value = forwarded.get(last_ns)
    if value is not None:
        return Awaited.came(value)
    # (Stamps beyond our newest encoder sample may be an old timeline's: no proof.)
    if (
        pending > STALE_SAMPLES
        or newest_encoder_ns - last_ns > STALE_SAMPLES * dt_ns
        or any(last_ns < s <= newest_encoder_ns for s in forwarded)
    ):
        return NEVER
    return ON_ITS_WAY
