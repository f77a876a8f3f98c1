"""What a node says about itself: repeating warnings throttled (with how many were held
back), state changes logged once each, and its counters on ``diagnostics``.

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
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from .qos import CONTROL_QOS

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class Throttle:
    """Logs a repeating message at most once per ``period`` wall seconds per key, saying
    how many times it happened in between."""

    def __init__(self, logger, period: float = 1.0) -> None:
        self.logger, self.period = logger, period
        self._last: dict[str, tuple[float, int]] = {}

    def warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        last, held = self._last.get(key, (-1e9, 0))
        if now - last < self.period:
            self._last[key] = (last, held + 1)
            return
        self._last[key] = (now, 0)
        self.logger.warning(text + (f' ({held} more like it since the last report)'
                                    if held else ''))


class StateLog:
    """A node's state in words, logged once on each change (info, or warning for the
    states named in ``warn_states``)."""

    def __init__(self, logger, initial: str, warn_states: tuple[str, ...] = ()) -> None:
        self.logger, self.state, self.warn_states = logger, initial, warn_states

    def set(self, state: str, detail: str = '') -> bool:
        """Enter ``state``; True if it changed (then it is logged)."""
        if state == self.state:
            return False
        self.state = state
        text = state + (f': {detail}' if detail else '')
        # (two call sites: rclpy refuses a second severity from one)
        if state in self.warn_states:
            self.logger.warning(text)
        else:
            self.logger.info(text)
        return True


class Diagnostics:
    """Publishes ``values()`` (a mapping of names to numbers or words) and ``level()``
    (OK, WARN or ERROR) as this node's DiagnosticStatus on ``diagnostics`` every
    ``period`` wall seconds."""

    def __init__(self, node, values: Callable[[], dict], level: Callable[[], bytes] = lambda: OK,
                 message: Callable[[], str] = lambda: '', period: float = 1.0) -> None:
        self.node, self.values, self.level, self.message = node, values, level, message
        self.pub = node.create_publisher(DiagnosticArray, 'diagnostics', CONTROL_QOS)
        self.timer = node.create_timer(period, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def status(self) -> DiagnosticStatus:
        return DiagnosticStatus(
            level=self.level(), name=self.node.get_fully_qualified_name(),
            message=self.message(), hardware_id='aeropend',
            values=[KeyValue(key=str(k), value=str(v)) for k, v in self.values().items()])

    def publish(self) -> None:
        msg = DiagnosticArray(status=[self.status()])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)

