"""What a node says about itself: throttled warnings, logged states, diagnostics.

Repeating warnings are throttled (saying how many were held back), state changes are
logged once each (a flapping state summed up), and the node's counters go out on
``diagnostics``.

rclpy's own ``throttle_duration_sec`` throttles per call site, so one helper that logs for
every input of a node would silence all but one of them: :class:`Throttle` keys on what
is said instead.

``diagnostics`` (``diagnostic_msgs/DiagnosticArray``, relative: ``/diagnostics`` for a
node in the root namespace, the ROS convention; ``<ns>/diagnostics`` in a namespaced
graph, so that a run's bag holds its own) carries one status per node, once a second of
wall time: its state and every counter (samples refused per reason, dropped, lost).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from .qos import CONTROL_QOS

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class Throttle:
    """Log a repeating message at most once per ``period`` wall seconds per key.

    Each report says how many times the message came in between.
    """

    def __init__(self, logger, period: float = 1.0) -> None:
        self.logger, self.period = logger, period
        self._last: dict[str, tuple[float, int]] = {}

    def warn(self, key: str, text: str) -> None:
        """Log ``text`` as a warning unless ``key`` was reported within the period."""
        now = time.monotonic()
        last, held = self._last.get(key, (-1e9, 0))
        if now - last < self.period:
            self._last[key] = (last, held + 1)
            return
        self._last[key] = (now, 0)
        self.logger.warning(
            text + (f' ({held} more like it since the last report)' if held else '')
        )


class StateLog:
    """A node's state in words, each change logged at once until the state flaps.

    ``state`` is always the current one (diagnostics show it); a change is logged at
    info, or warning for the states named in ``warn_states``.

    A state that flaps (on a loaded machine: the plant's unpowered/running, the motor's
    watchdog tripped/cleared; figures in docs/notes/node-runtime.md) would drown
    everything else in the log. So once ``burst`` changes have been logged within
    ``window_s`` seconds, further changes are held and summed up once per window, in
    one line: how many changes, how long in each state, and the state it is in now
    with what its newest change said. A window without changes ends the summing up,
    and so does a change after ``quiet_s`` without one (a new event after a quiet
    spell is news): that change is logged at once again. The first change is always
    logged at once (a user must see the first trip when it happens).

    Windows close on the next change or on :meth:`flush`, which a node calls every
    second (:meth:`of` sets that up), so a summary never waits for a change that
    does not come. ``clock`` (monotonic seconds) is for tests.
    """

    def __init__(
        self,
        logger,
        initial: str,
        warn_states: tuple[str, ...] = (),
        *,
        window_s: float = 10.0,
        burst: int = 4,
        quiet_s: float = 5.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if window_s <= 0 or burst < 1 or quiet_s <= 0:
            raise ValueError(
                f'need window_s > 0, burst >= 1 and quiet_s > 0, got '
                f'{window_s}, {burst}, {quiet_s}'
            )
        self.logger, self.state, self.warn_states = logger, initial, warn_states
        self.window_s, self.burst, self.quiet_s = float(window_s), int(burst), float(quiet_s)
        self.clock = clock
        self.changes = 0  # every change, logged or summed up
        self._entered = clock()  # when the current state was entered
        self._logged: deque[float] = deque()  # times of the changes logged in a window
        self._window: _FlapWindow | None = None  # while summing up

    @classmethod
    def of(cls, node, initial: str, warn_states: tuple[str, ...] = (), **kwargs) -> StateLog:
        """Make a node's state log, flushed by a one-second wall-time timer of the node."""
        log = cls(node.get_logger(), initial, warn_states, **kwargs)
        node.create_timer(1.0, log.flush, clock=Clock(clock_type=ClockType.STEADY_TIME))
        return log

    def set(self, state: str, detail: str = '') -> bool:
        """Enter ``state``; True if it changed (then it is logged or summed up)."""
        if state == self.state:
            return False
        now = self.clock()
        previous, entered = self.state, self._entered
        self.changes += 1
        text = state + (f': {detail}' if detail else '')
        if self._window is not None and now - entered >= self.quiet_s:
            self._close(now)  # after a quiet spell: this change is news
            self._end_summing()
        self.state, self._entered = state, now
        if self._window is not None:
            self._window.left(previous, entered, now)
            self._window.changes += 1
            self._window.newest = text
            self.flush()
            return True
        while self._logged and now - self._logged[0] > self.window_s:
            self._logged.popleft()
        if len(self._logged) >= self.burst:
            self._window = _FlapWindow(now)
            text += (
                f' ({len(self._logged) + 1} changes within {self.window_s:g} s: further '
                f'changes are summed up every {self.window_s:g} s)'
            )
        else:
            self._logged.append(now)
        self._say(text, state in self.warn_states)
        return True

    def flush(self) -> None:
        """Close a summing-up window that is over.

        Say what it held or, if nothing changed in it, go back to logging each change.
        """
        w = self._window
        if w is None:
            return
        now = self.clock()
        if now - w.start < self.window_s:
            return
        if not w.changes:
            self._end_summing()
            return
        self._close(now)
        self._window = _FlapWindow(now)

    def _close(self, now: float) -> None:
        """Say what the summing-up window held until ``now`` (nothing if no change)."""
        w = self._window
        if not w.changes:
            return
        w.left(self.state, self._entered, now)
        spent = ', '.join(f'{s} {t:.1f} s' for s, t in w.spent.items())
        self._say(
            f'{w.changes} state changes in the last {now - w.start:.1f} s ({spent}); '
            f'now {w.newest}',
            any(s in self.warn_states for s in w.spent),
        )

    def _end_summing(self) -> None:
        self._window = None
        self._logged.clear()

    def _say(self, text: str, warn: bool) -> None:
        # (two call sites: rclpy refuses a second severity from one)
        if warn:
            self.logger.warning(text)
        else:
            self.logger.info(text)


class _FlapWindow:
    """What a summing-up window of :class:`StateLog` holds."""

    def __init__(self, start: float) -> None:
        self.start = start
        self.changes = 0
        self.newest = ''
        self.spent: dict[str, float] = {}  # state -> seconds in it within the window

    def left(self, state: str, entered: float, now: float) -> None:
        """Count the time in ``state``, entered at ``entered``, until ``now``."""
        self.spent[state] = self.spent.get(state, 0.0) + now - max(entered, self.start)


class Diagnostics:
    """Publish a node's DiagnosticStatus on ``diagnostics`` every ``period`` wall seconds.

    The status carries ``values()`` (a mapping of names to numbers or words), ``level()``
    (OK, WARN or ERROR) and ``message()``.
    """

    def __init__(
        self,
        node,
        values: Callable[[], dict],
        level: Callable[[], bytes] = lambda: OK,
        message: Callable[[], str] = lambda: '',
        period: float = 1.0,
    ) -> None:
        self.node, self.values, self.level, self.message = node, values, level, message
        self.pub = node.create_publisher(DiagnosticArray, 'diagnostics', CONTROL_QOS)
        self.timer = node.create_timer(
            period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def status(self) -> DiagnosticStatus:
        """Return the node's DiagnosticStatus as it is now."""
        return DiagnosticStatus(
            level=self.level(),
            name=self.node.get_fully_qualified_name(),
            message=self.message(),
            hardware_id='aeropend',
            values=[KeyValue(key=str(k), value=str(v)) for k, v in self.values().items()],
        )

    def publish(self) -> None:
        """Publish :meth:`status`, stamped with the node's clock (the timer's callback)."""
        msg = DiagnosticArray(status=[self.status()])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)
