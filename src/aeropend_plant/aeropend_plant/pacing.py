"""The plant's pacing: when it steps, on which torque, and the state it says it is in.

In realtime the plant steps with the wall clock (catching up in bursts after a late
tick, skipping sim time after a stall) on the newest applied torque, held for at most
``torque_timeout``; in lockstep it steps once the torque for its current sample has come,
or on zero torque after ``lockstep_timeout``. The plant node (``nodes/plant_node.py``) runs the
timers, the inputs and the log; the decisions are here without ROS
(``tests/test_pacing.py``), and the states are a ``PlantState`` rather than free text.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

NS_PER_S = 1_000_000_000
#: realtime: samples published per tick at most when catching up with the wall clock
MAX_BURST = 50
#: realtime: wall seconds behind after which sim time skips ahead instead of catching up
MAX_BEHIND_S = 0.5


class PlantState(enum.StrEnum):
    """What the plant says it is doing (diagnostics' message; logged on each change)."""

    WAITING = 'waiting to start'
    RUNNING = 'running'
    #: realtime: no applied torque for ``torque_timeout``: stepping on zero torque
    UNPOWERED = 'unpowered: no applied torque'
    #: lockstep: no applied torque within ``lockstep_timeout``: stepping on zero torque
    STALLED = 'stalled: stepping on zero torque'

    @property
    def warns(self) -> bool:
        """Whether the state is a warning (the rod steps on zero torque)."""
        return self in WARN_STATES


#: the states said as warnings
WARN_STATES = (PlantState.UNPOWERED, PlantState.STALLED)


@dataclass(frozen=True)
class Change:
    """A change of the plant's state, and what to say with it."""

    state: PlantState
    detail: str


@dataclass(frozen=True)
class Tick:
    """Realtime: what one tick of the wall-clock timer does.

    Attributes
    ----------
    steps : int
        Samples to step and publish now (at most ``MAX_BURST``).
    catch_up_ns : int
        Sim time the tick found the plant behind beyond one period [ns] (0: on time):
        the loop was open meanwhile, the rod ran on the held torque.
    skipped_ns : int
        Sim time skipped ahead after a stall over ``MAX_BEHIND_S`` [ns] (0: none).
    """

    steps: int
    catch_up_ns: int = 0
    skipped_ns: int = 0


class RealtimePacer:
    """Realtime: sample k is due ``k`` periods of wall time after sample 0.

    A tick that comes late catches up with a burst of at most ``max_burst`` samples,
    rather than letting sim time fall behind; only a stall of more than
    ``max_behind_s`` (a suspended process: catching up would flood the graph with old
    samples) skips sim time ahead.

    Parameters
    ----------
    dt_ns : int
        The sample period [ns].
    max_burst : int
        Samples per tick at most.
    max_behind_s : float
        Wall seconds behind beyond which sim time skips ahead.
    """

    def __init__(
        self, dt_ns: int, max_burst: int = MAX_BURST, max_behind_s: float = MAX_BEHIND_S
    ) -> None:
        self.dt_ns, self.max_burst, self.max_behind_s = dt_ns, max_burst, max_behind_s
        self.t0_wall_ns = 0  # wall time of sample 0 (moved on a skip)
        self.skipped_ns = 0  # sim time skipped after stalls
        self.late_ticks = 0  # ticks that found more than one sample due

    def start(self, wall_ns: int) -> None:
        """Sample 0 is published at wall time ``wall_ns``."""
        self.t0_wall_ns = wall_ns

    def tick(self, wall_ns: int, k: int) -> Tick:
        """Take a tick at wall time ``wall_ns`` with sample ``k`` the newest published.

        Parameters
        ----------
        wall_ns : int
            The pacing clock's time [ns].
        k : int
            The newest sample published.

        Returns
        -------
        Tick
            How many samples to step now, and how far behind the tick found the plant.
        """
        behind = (wall_ns - self.t0_wall_ns) // self.dt_ns - k
        if behind <= 0:
            return Tick(0)
        catch_up_ns = 0
        if behind > 1:
            self.late_ticks += 1
            catch_up_ns = (behind - 1) * self.dt_ns
        skipped_ns = 0
        if behind * (self.dt_ns / NS_PER_S) > self.max_behind_s:
            skipped_ns = (behind - 1) * self.dt_ns
            self.t0_wall_ns += skipped_ns
            self.skipped_ns += skipped_ns
            behind = 1
        return Tick(min(behind, self.max_burst), catch_up_ns, skipped_ns)


class HeldTorque:
    """Realtime: the newest applied torque, held for at most ``timeout_ns`` of sim time.

    Then the rod is taken as unpowered (zero torque), as a motor driver's signal-loss
    fail-safe would, so a dead motor node never leaves the rod driven by a stale torque.
    Judged by the torque's stamp, not its value: a motor that delivers 0 N m (clamped, or
    its motors off) is there, and a dead one whose last word was 0 N m is not.

    Parameters
    ----------
    timeout_ns : int
        Sim time a torque is held [ns] (``torque_timeout``).
    """

    def __init__(self, timeout_ns: int) -> None:
        self.timeout_ns = timeout_ns
        self.tau = 0.0  # the torque held over the current sample
        self.stamp = 0  # its stamp
        self.seen = False  # an applied torque has come
        self.lost = False  # it came, then stopped (unpowered since)

    def offer(self, stamp: int, tau: float, t_ns: int) -> bool:
        """Take an applied torque, with the plant at ``t_ns``; False if it is stale.

        The newest stamp is held (the motor's answers and trips may interleave).
        """
        if t_ns - stamp > self.timeout_ns:
            return False
        if stamp >= self.stamp:
            self.tau, self.stamp = tau, stamp
            self.seen = True
        return True

    def follow(self, t_ns: int, state: PlantState) -> Change | None:
        """Before stepping from ``t_ns``: drop a torque held too long to zero.

        Parameters
        ----------
        t_ns : int
            The plant's current sample [ns].
        state : PlantState
            The plant's state.

        Returns
        -------
        Change or None
            ``UNPOWERED`` when the torque is dropped while running, ``RUNNING`` when a
            torque comes while not; None if the state stays.
        """
        if t_ns - self.stamp > self.timeout_ns:
            self.tau = 0.0
            if state is PlantState.RUNNING:
                self.lost = self.seen
                return Change(
                    PlantState.UNPOWERED,
                    f'none since t = {self.stamp / NS_PER_S:g} s' if self.seen else 'none yet',
                )
            return None
        if state is not PlantState.RUNNING:
            how = 'again at' if self.lost else 'from'
            return Change(
                PlantState.RUNNING, f'applied torque {how} t = {self.stamp / NS_PER_S:g} s'
            )
        return None


class LockstepPacer:
    """Lockstep: step k+1 once the applied torque stamped t_k has come.

    If none comes within ``timeout_s`` of wall time (a dead motor or controller) the
    plant is ``STALLED``: it steps on zero torque, the motors' fail-safe state, once per
    supervision tick until a torque for its current step comes again.

    Parameters
    ----------
    timeout_s : float
        Wall seconds to wait for a torque (``lockstep_timeout``).
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.last_progress_s: float | None = None  # wall time of the newest sample

    def published(self, now_s: float) -> None:
        """Note a sample published at wall time ``now_s`` (monotonic seconds)."""
        self.last_progress_s = now_s

    @staticmethod
    def steps_on(stamp: int, t_ns: int) -> bool:
        """Whether a torque stamped ``stamp`` steps the plant at ``t_ns``.

        One for a step it is not at (an older one, after a stall) does not.
        """
        return stamp == t_ns

    def supervise(self, now_s: float, t_ns: int, state: PlantState) -> Change | None:
        """At a supervision tick: ``STALLED`` once no torque came for ``timeout_s``."""
        if self.last_progress_s is None:  # (nothing published yet: not started)
            return None
        waited = now_s - self.last_progress_s
        if state is not PlantState.STALLED and waited > self.timeout_s:
            return Change(
                PlantState.STALLED,
                f'no applied torque for t = {t_ns / NS_PER_S:g} s within '
                f'{waited:.2f} s (fail-safe) until one comes',
            )
        return None
