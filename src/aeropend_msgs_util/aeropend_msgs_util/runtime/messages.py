"""Stamped standard messages used on the aeropend topics, and time conversions.

Time is carried as integer nanoseconds: sample k of a run at period dt_ns is stamped
exactly k * dt_ns, so stamps compare equal across nodes and runs (no float drift).

Joint-space quantities travel as sensor_msgs/JointState: the encoder and the reference
in ``position`` (rad), torques in ``effort`` (N·m, about the pivot), and the motor
voltages in ``effort`` of the joints ``left_motor``/``right_motor`` (volts: the effort
variable of an electric actuator).
"""

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ..cdr import PIVOT  # noqa: F401  (re-exported: the joint every node names)

NS_PER_S = 1_000_000_000


def ns_to_time(ns: int) -> Time:
    """Convert integer nanoseconds to a builtin_interfaces/Time."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def time_to_ns(stamp: Time) -> int:
    """Convert a builtin_interfaces/Time to integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def seconds_to_ns(seconds: float) -> int:
    """Convert seconds to integer nanoseconds, rounded to the nearest."""
    return int(round(seconds * NS_PER_S))


def clock(ns: int) -> Clock:
    """Build a rosgraph_msgs/Clock at ``ns`` nanoseconds."""
    return Clock(clock=ns_to_time(ns))


def joint_state(
    ns: int, names=(PIVOT,), *, position=(), velocity=(), effort=(), frame_id: str = ''
) -> JointState:
    """Build a sensor_msgs/JointState stamped ``ns`` nanoseconds.

    Parameters
    ----------
    ns : int
        The stamp, in nanoseconds.
    names : sequence of str
        The joint names (by default the pivot alone).
    position, velocity, effort : sequence of float
        The joint values, converted to float; empty by default.
    frame_id : str
        The header's frame.
    """
    msg = JointState()
    msg.header.stamp = ns_to_time(ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def stamp_ns(msg) -> int:
    """Return a stamped message's header stamp in integer nanoseconds."""
    return time_to_ns(msg.header.stamp)


class JointSample:
    """One JointState message, built once and refilled for every sample of a stream.

    Constructing a message costs about 15 times refilling one, at 1 kHz in every node.
    A publisher serializes the message when ``publish`` is called, so refilling it
    afterwards is safe.
    """

    def __init__(self, names=(PIVOT,), field: str = 'position') -> None:
        self.msg = joint_state(0, names, **{field: [0.0] * len(names)})
        self.stamp = self.msg.header.stamp
        self.values = getattr(self.msg, field)  # an array.array: item writes are cheap

    def fill(self, ns: int, *values: float) -> JointState:
        """Restamp the message at ``ns`` and set its first values; return it."""
        self.stamp.sec, self.stamp.nanosec = divmod(ns, NS_PER_S)
        for i, v in enumerate(values):
            self.values[i] = v
        return self.msg


class ClockSample:
    """One rosgraph_msgs/Clock, refilled for every tick (see JointSample)."""

    def __init__(self) -> None:
        self.msg = clock(0)
        self.stamp = self.msg.clock

    def fill(self, ns: int) -> Clock:
        """Set the clock to ``ns`` nanoseconds; return the message."""
        self.stamp.sec, self.stamp.nanosec = divmod(ns, NS_PER_S)
        return self.msg
