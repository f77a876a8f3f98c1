"""Match reports: what each node's endpoints have matched, for a supervisor to wait on.

A reliable, volatile DDS writer never sends a sample to a reader it has not matched yet,
and discovery is not simultaneous across processes: that a supervisor's graph view is
complete does not mean every other process has matched every endpoint. In lockstep one
lost step-0 sample stalls the whole loop. So every aeropend executable reports, latched
on its hidden ``~/_matched`` topic (hidden topics are not recorded), a JSON object
``{"pub": {topic: matched readers}, "sub": {topic: matched writers}}`` (the fewest over
a node's endpoints on a topic) whenever it changes, and a supervisor compares it with
the endpoints its graph shows before starting the loop.
"""

from __future__ import annotations

import json

from rclpy.clock import Clock, ClockType
from rclpy.qos import QoSCompatibility, qos_check_compatible
from std_msgs.msg import String

from .qos import LATCHED_QOS

MATCHED_TOPIC = '_matched'  # under the node's name: <ns>/<node>/_matched


def compatible(writer_qos, reader_qos) -> bool:
    """Tell whether a writer and a reader with these QoS profiles can ever match."""
    return qos_check_compatible(writer_qos, reader_qos)[0] != QoSCompatibility.ERROR


def matched_counts(node, skip=()) -> dict[str, dict[str, int]]:
    """Count the fewest matched peers per topic over a node's endpoints.

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose publishers and subscriptions are counted.
    skip : collection of endpoints
        Endpoints left out (the reporter's own publisher).

    Returns
    -------
    dict
        ``{'pub': {topic: matched readers}, 'sub': {topic: matched writers}}``, the
        fewest over the node's endpoints on each topic.
    """
    out: dict[str, dict[str, int]] = {'pub': {}, 'sub': {}}
    for kind, endpoints, count in (
        ('pub', node.publishers, lambda e: e.get_subscription_count()),
        ('sub', node.subscriptions, lambda e: e.get_publisher_count()),
    ):
        for e in endpoints:
            if e in skip:
                continue
            n = count(e)
            out[kind][e.topic_name] = min(n, out[kind].get(e.topic_name, n))
    return out


class MatchReporter:
    """Publish ``matched_counts(node)`` on ``~/_matched`` whenever it changes.

    The counts are checked every ``period`` wall seconds (wall time: sim time does not
    move before the loop starts) for the first ``fast_for`` seconds, when a supervisor
    waits on them, then every ``slow_period``: a peer may restart, and a check costs the
    loop a few hundred µs.
    """

    def __init__(
        self, node, period: float = 0.05, fast_for: float = 10.0, slow_period: float = 0.5
    ) -> None:
        self.node = node
        self.pub = node.create_publisher(String, f'~/{MATCHED_TOPIC}', LATCHED_QOS)
        self.last = None
        self.slow_period = slow_period
        self.fast_left = int(fast_for / period)
        self.timer = node.create_timer(
            period, self.report, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def report(self) -> None:
        """Publish the counts if they changed (the timer's callback)."""
        text = json.dumps(matched_counts(self.node, skip=(self.pub,)), sort_keys=True)
        if text != self.last:
            self.last = text
            self.pub.publish(String(data=text))
        if self.fast_left > 0:
            self.fast_left -= 1
            if self.fast_left == 0:
                self.node.destroy_timer(self.timer)
                self.timer = self.node.create_timer(
                    self.slow_period, self.report, clock=Clock(clock_type=ClockType.STEADY_TIME)
                )
