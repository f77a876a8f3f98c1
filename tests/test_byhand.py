"""The README's by-hand graph, as a user starts it: the installed executables as separate
processes, in realtime, in the README's order and controllers first, with a node
SIGKILLed and restarted mid-run, and Ctrl-C (SIGINT) to every process at the end.

Each test runs 10 s of sim time with the π step at 1 s and checks, from the bag and the
processes: the rod ends within 0.05 rad of π; at least 95 % of the encoder samples are
answered by a command (after a restart: of those since the restarted node is up); the
recorder lost under 1 % of the encoder samples and says exactly how many in
metadata.yaml; sim time keeps at least 0.9 of wall time; every process exits with code 0
within 10 s of SIGINT and printed no traceback. A restarted node resumes the loop within
0.1 s of sim time after it is up. Realtime cannot be deterministic: the thresholds are
what a working graph meets with a wide margin on this machine (see the README's
by-hand figures), not the values measured.

Marked ``realtime``: they take about a minute and a half in all.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from aeropend_control.analysis import load_series
from aeropend_control.byhand import README_ORDER, ByHandGraph
from aeropend_msgs_util.bag import BagReader
from aeropend_msgs_util.messages import time_to_ns
from aeropend_msgs_util.qos import CLOCK_QOS, LATCHED_QOS

pytestmark = pytest.mark.realtime

RATE_HZ = 1000.0
END_S = 10.0
CONTROLLERS_FIRST = ('hinf', 'recorder', 'motor', 'reference', 'plant')


class Observer:
    """The test's own view of the graph: sim time against wall time, and the match
    reports the executables publish (``<node>/_matched``)."""

    def __init__(self, domain: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('byhand_observer', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_ns = -1
        self.first = None   # (wall, sim) at the first tick seen
        self.last = None
        self.reports: dict[str, dict] = {}
        self.node.create_subscription(ClockMsg, '/clock', self._on_clock, CLOCK_QOS)
        for name in ('plant', 'motor', 'reference', 'hinf', 'recorder'):
            self.node.create_subscription(
                String, f'/{name}/_matched',
                lambda msg, n=name: self.reports.__setitem__(n, json.loads(msg.data)),
                LATCHED_QOS)

    def _on_clock(self, msg) -> None:
        self.sim_ns = time_to_ns(msg.clock)
        now = time.monotonic()
        if self.first is None:
            self.first = (now, self.sim_ns)
        self.last = (now, self.sim_ns)

    def wait(self, condition, what: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.01)

    def wait_sim(self, t: float, graph: ByHandGraph, timeout: float = 60.0) -> None:
        def reached():
            assert not graph.dead(), f'a node died: {graph.dead()}'
            return self.sim_ns >= t * 1e9
        self.wait(reached, f'sim time {t} s', timeout)

    def matched(self, name: str, subs: tuple[str, ...]) -> bool:
        report = self.reports.get(name, {}).get('sub', {})
        return all(report.get(t, 0) >= 1 for t in subs)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def byhand(tmp_path, ros_domain):
    bag = tmp_path / 'bag'
    graph = ByHandGraph(tmp_path / 'logs', {
        'plant': {'rate_hz': RATE_HZ},
        'hinf': {'rate_hz': RATE_HZ, 'design': 'published'},
        'recorder': {'bag_dir': str(bag)},
    }, {'ROS_DOMAIN_ID': str(ros_domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        # a SIGKILLed process leaves Fast DDS's shared-memory files behind: no SHM here
        'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'})
    observer = Observer(ros_domain)
    yield graph, observer, bag
    observer.close()
    graph.close()


def _stop_and_check(graph: ByHandGraph) -> None:
    exits = graph.interrupt(timeout=10.0)
    slow = [(n, c, round(t, 2)) for n, c, t in exits if c != 0 or t > 10.0]
    assert not slow, f'not stopped cleanly by SIGINT within 10 s: {slow}'
    for name, text in graph.logs().items():
        assert 'Traceback' not in text, f'{name} printed a traceback:\n{text[-2000:]}'


def _check_run(bag, observer: Observer, answered_since: float = 0.0) -> dict:
    series = load_series(bag)
    enc, cmd = series['encoder'], series['torque_command']
    assert abs(enc.v[-1] - math.pi) < 0.05, f'the rod ends at {enc.v[-1]:.4f} rad'
    # answered: encoder samples (since the given time) with a command of the same stamp
    ticks = np.round(enc.t * RATE_HZ).astype(np.int64)
    since = ticks >= answered_since * RATE_HZ
    answered = np.isin(ticks[since], np.round(cmd.t * RATE_HZ).astype(np.int64)).mean()
    assert answered >= 0.95, f'only {answered:.1%} of the encoder samples answered'
    # the recorder lost under 1 % of the encoder samples, and says exactly how many
    expected = ticks[-1] - ticks[0] + 1
    missing = int(expected - len(np.unique(ticks)))
    with BagReader(bag) as reader:
        declared = reader.lost_counts()
    assert declared.get('/encoder') == missing, (declared, missing)
    assert missing / expected < 0.01, f'{missing} of {expected} encoder samples lost'
    (w0, s0), (w1, s1) = observer.first, observer.last
    ratio = (s1 - s0) * 1e-9 / (w1 - w0)
    assert ratio >= 0.9, f'sim time kept {ratio:.2f} of wall time'
    return {'answered': answered, 'missing': missing, 'sim_per_wall': ratio}


@pytest.mark.parametrize('order', [README_ORDER, CONTROLLERS_FIRST],
                         ids=['readme-order', 'controllers-first'])
def test_by_hand_graph_tracks_the_pi_step_in_realtime(byhand, order):
    graph, observer, bag = byhand
    graph.start(*order)
    observer.wait_sim(END_S, graph)
    _stop_and_check(graph)
    _check_run(bag, observer)


@pytest.mark.parametrize('victim, inputs', [
    ('hinf', ('/encoder', '/reference')),
    ('motor', ('/torque_command', '/clock')),
    ('reference', ('/clock',)),
])
def test_a_node_killed_and_restarted_mid_run_resumes_the_loop(byhand, victim, inputs):
    graph, observer, bag = byhand
    graph.start(*README_ORDER)
    observer.wait_sim(2.0, graph)
    graph.kill(victim)
    observer.reports.pop(victim, None)
    observer.wait_sim(2.5, graph)
    graph.start(victim)
    observer.wait(lambda: observer.matched(victim, inputs), f'{victim} up again')
    t_up = observer.sim_ns * 1e-9
    observer.wait_sim(END_S, graph)
    _stop_and_check(graph)
    series = load_series(bag)
    # the loop resumed: commands, applied torques and references come again
    topic = {'hinf': 'torque_command', 'motor': 'applied_torque',
             'reference': 'reference'}[victim]
    after = series[topic].t[series[topic].t > t_up]
    assert len(after) and after[0] - t_up <= 0.1, \
        f'{topic} resumed {after[0] - t_up if len(after) else None} s after {victim} was up'
    _check_run(bag, observer, answered_since=t_up + 0.1)
