"""A controller's sampling: which reference answers an encoder sample, and when it computes.

The controller node (``nodes/controller_node.py``) pairs each encoder sample with a
reference sample: in lockstep by stamp (deterministic, so runs and replays are
bit-identical), in realtime by sample and hold (the newest reference at or before the
sample). It computes at its own rate (``rate_hz``) and holds its output in between (a
zero-order hold). All of it is bookkeeping of stamps, kept here without ROS so that it is
tested on its own (``tests/test_sampling.py``).
"""

from __future__ import annotations

import bisect
import enum
from dataclasses import dataclass

#: stored reference stamps at most (the node's bound on every queue)
MAX_REFERENCES = 1000


class Arrival(enum.Enum):
    """Where an input awaited by stamp (lockstep) is."""

    #: it came, or what it would say is known (the rod got no torque)
    IN = 'in'
    #: it is on its way: wait for it (a couple of samples behind is only reordering)
    ON_ITS_WAY = 'on its way'
    #: it cannot come any more: go on without it
    NEVER = 'never'


@dataclass(frozen=True)
class Awaited:
    """An input awaited for one of the controller's samples (lockstep).

    Parameters
    ----------
    arrival : Arrival
        Where it is.
    value : float or None
        Its value if ``arrival`` is ``Arrival.IN``, else None.
    """

    arrival: Arrival
    value: float | None = None

    @classmethod
    def came(cls, value: float) -> Awaited:
        """Say the input is in, with ``value``."""
        return cls(Arrival.IN, value)

    def sample(self, stamp: int) -> tuple[int, float] | None:
        """``(stamp, value)`` if it is in, else None (what the conditioning takes)."""
        if self.arrival is not Arrival.IN or self.value is None:
            return None
        return stamp, self.value


ON_ITS_WAY = Awaited(Arrival.ON_ITS_WAY)
NEVER = Awaited(Arrival.NEVER)


class References:
    """The reference samples kept by stamp, oldest first, at most ``capacity`` of them.

    Parameters
    ----------
    capacity : int
        Stamps kept at most; the oldest one goes first.
    """

    def __init__(self, capacity: int = MAX_REFERENCES) -> None:
        self.capacity = capacity
        self._values: dict[int, float] = {}
        self._stamps: list[int] = []  # sorted

    def __len__(self) -> int:
        """Return the number of stamps kept."""
        return len(self._stamps)

    def __contains__(self, ns: object) -> bool:
        """Return whether a reference stamped ``ns`` is kept."""
        return ns in self._values

    @property
    def oldest(self) -> int | None:
        """The oldest stamp kept, or None."""
        return self._stamps[0] if self._stamps else None

    @property
    def newest(self) -> int | None:
        """The newest stamp kept, or None."""
        return self._stamps[-1] if self._stamps else None

    def add(self, ns: int, r: float) -> None:
        """Keep reference ``r`` stamped ``ns`` (a repeated stamp overwrites)."""
        if ns not in self._values:
            bisect.insort(self._stamps, ns)
        self._values[ns] = r
        if len(self._stamps) > self.capacity:
            del self._values[self._stamps.pop(0)]

    def clear(self) -> None:
        """Forget every reference (a new timeline of them)."""
        self._values.clear()
        self._stamps.clear()

    def drop_after(self, ns: int) -> None:
        """Forget those stamped after ``ns`` (the encoder's time jumped back to ``ns``)."""
        i = bisect.bisect_right(self._stamps, ns)
        for stamp in self._stamps[i:]:
            del self._values[stamp]
        del self._stamps[i:]

    def keep_from(self, ns: int) -> None:
        """Forget all but the newest at or before ``ns`` and those after it.

        The newest before a sample may stand in for a lost one.
        """
        i = max(bisect.bisect_right(self._stamps, ns) - 1, 0)
        for stamp in self._stamps[:i]:
            del self._values[stamp]
        del self._stamps[:i]

    def paired(self, ns: int, dt_ns: int) -> float | None:
        """Lockstep: the reference of encoder sample ``ns``.

        The reference of the same stamp; if that one is missing but a later one has come
        (so it was lost), the newest before ``ns``, or with none before (the very first
        was lost) the next one if it is within a controller period ``dt_ns``: one lost
        sample must not silence the controller.

        Parameters
        ----------
        ns : int
            The encoder sample's stamp [ns].
        dt_ns : int
            The controller's period [ns].

        Returns
        -------
        float or None
            The reference, or None while it has not arrived (or never will: see
            :meth:`oldest`).
        """
        if ns in self._values:
            return self._values[ns]
        stamps = self._stamps
        if not stamps or stamps[-1] < ns:
            return None  # not arrived yet
        i = bisect.bisect_right(stamps, ns)
        if i:
            return self._values[stamps[i - 1]]
        return self._values[stamps[0]] if stamps[0] - ns <= dt_ns else None

    def held(self, ns: int) -> float | None:
        """Realtime: the newest reference at or before ``ns`` (sample and hold).

        The oldest one kept if all came later; None before the first one.
        """
        stamps = self._stamps
        if not stamps:
            return None
        i = bisect.bisect_right(stamps, ns)
        return self._values[stamps[i - 1] if i else stamps[0]]


class SampleGrid:
    """The controller's own sample instants: multiples of its period ``dt_ns``.

    An encoder sample at or after the next instant is computed on (and moves the grid
    on); one before it is answered with the held output (zero-order hold).

    Parameters
    ----------
    dt_ns : int
        The controller's period [ns] (``1 / rate_hz``).
    """

    def __init__(self, dt_ns: int) -> None:
        self.dt_ns = dt_ns
        self.next_ns = 0

    def due(self, ns: int) -> bool:
        """Whether a sample stamped ``ns`` is computed on (else the output is held)."""
        return ns >= self.next_ns

    def computed(self, ns: int) -> None:
        """Move the next instant on past ``ns``, a sample computed on (the grid's next)."""
        if self.next_ns <= ns:
            self.next_ns = (ns // self.dt_ns + 1) * self.dt_ns

    def reset(self) -> None:
        """Start over (a new timeline): the next sample is due whatever its stamp."""
        self.next_ns = 0


def newest_at_or_before(store: dict[int, float], ns: int) -> tuple[int, float] | None:
    """``(stamp, value)`` of the newest entry stamped at or before ``ns``, or None.

    Parameters
    ----------
    store : dict[int, float]
        Values by stamp, filled in stamp order (one writer each): the newest are at the end.
    ns : int
        The stamp [ns].
    """
    for stamp in reversed(store):
        if stamp <= ns:
            return stamp, store[stamp]
    return None


def forget_before(stores: tuple[dict[int, float], ...], keep_ns: int) -> None:
    """Drop the entries stamped before ``keep_ns`` from each store.

    The stores are filled in stamp order, as dicts keep it: the oldest first.
    """
    for store in stores:
        while store:
            oldest = next(iter(store))
            if oldest >= keep_ns:
                break
            del store[oldest]
