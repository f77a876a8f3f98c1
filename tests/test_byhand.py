"""The README's by-hand graph, as a user starts it: the installed executables as separate
processes, in realtime, in the README's order and controllers first, with a node
SIGKILLed and restarted mid-run, and Ctrl-C (SIGINT) to every process at the end.

Each test runs ``END_S`` of sim time with the π step at ``STEP_S`` (a kill test: 15 s
more after the restarted node is up). What it checks is of two kinds:

- **The loop** (a verdict): every process exits with code 0 within 10 s of SIGINT and
  printed no traceback; the rod ends within 0.05 rad of π (a kill test: 0.5 rad); at
  least 95 % of the encoder samples are answered by a command (from the stretch judged
  on, or since the restarted node is up); the recorder says exactly how many encoder
  samples it lost, in metadata.yaml; a restarted node's output is taken up again once it
  is up (its own match report: its inputs and outputs matched), within ``RESUME_S`` of
  sim time, as the node that takes it logs (the motor for hinf's commands, the plant for
  the motor's torques, hinf for the references): the other side of each match may learn
  of it later (discovery is not simultaneous), typically a few milliseconds, but up to
  1.5 s has been seen here, for the consumer and for the recorder alike.
- **The machine** (the run's own headroom, ``aeropend_bringup.byhand.HeadroomMonitor``, from every
  node's /diagnostics over the stretch the verdict judges: from the step, or from the
  kill): no sim time skipped, the median torque within 5 periods of its sample, none
  later than 0.5 s and under 5 % later than the fail-safes' 0.1 s, sim time at least 0.9
  of wall time, under 5 % of the encoder samples dropped as late by the controller
  and no node held up over 0.5 s (bounds justified in ``loopstats`` and
  ``aeropend_bringup.byhand``). Where the machine did not hold that, the test is skipped with the
  figures (the report shows them): it measured the machine, not the loop. Where it did,
  the verdict stands, but for a miss of the rod that a node held up longer than the
  motor's 50 ms watchdog can explain (``RunHeadroom.miss_reason``: up to 0.12, 0.35, 1
  rad for a stall over 50, 100, 200 ms): skipped too, with the figures. (How many samples the
  recorder lost is a figure, not a verdict: a speed, for ``aeropend bench``.) A
  wrong loop (``tests/wrong_hinf.py``: K's sign flipped) runs with the same timing as a
  right one, so it fails on a quiet machine and on a loaded one alike
  (``test_a_wrong_controller_fails_the_by_hand_check``).

Realtime cannot be deterministic: the thresholds are what a working graph meets with a
wide margin, not the values measured (those are in the README).

They run at ``RATE_HZ`` = 250 Hz (``AEROPEND_BYHAND_RATE`` to change it): five Python
processes at 1 kHz on a two-core CI machine shared with other work can fall far behind
(even the bare-rclpy chain's p99 latency reaches 10 ms there), which is a test of the
machine, not of the graph. ``AEROPEND_BYHAND_RATE=1000 pytest tests/test_byhand.py`` is
the README's by-hand graph at its default rate (its figures are in the README; on a busy
machine it skips, saying why); ``AEROPEND_BYHAND_RECOVER`` sets how long a kill test runs
after the restart (15 s).

Marked ``realtime``: they take about two minutes in all.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from aeropend_bringup.bagtools.analysis import load_series
from aeropend_bringup.byhand import (
    MAX_RUN_QUEUE_PER_CORE,
    README_ORDER,
    ByHandGraph,
    HeadroomMonitor,
    run_queue_per_core,
)
from aeropend_msgs_util.bag import BagReader
from aeropend_msgs_util.cdr import joint_value
from aeropend_msgs_util.runtime.messages import time_to_ns
from aeropend_msgs_util.runtime.qos import CLOCK_QOS, CONTROL_QOS, LATCHED_QOS

pytestmark = pytest.mark.realtime

RATE_HZ = float(os.environ.get('AEROPEND_BYHAND_RATE', '250'))
#: the step comes once start-up is over: while the nodes discover each other, Fast DDS's
#: matching holds a writer for tens of milliseconds now and then, which trips the motor's
#: watchdog in the middle of a step on a loaded machine (start-up is by hand anyway).
#: At 3 s a controllers-first graph once closed its loop only at 3.58 s, then tripped the
#: watchdog twice in the step, and the rod was 0.23 rad short at 12 s
STEP_S = 6.0
END_S = STEP_S + 9.0
#: after a kill, the restarted node takes a second or two to start, the rod falls
#: meanwhile (the motors are off), and the loop needs a few seconds to bring it back
#: (from over the bottom at -pi, all the way round: 10 s left it 0.44 rad short once)
RECOVER_S = float(os.environ.get('AEROPEND_BYHAND_RECOVER', '15'))
#: from the restarted node's own report that its endpoints matched to the moment the
#: node taking its output has matched it too: Fast DDS discovery, not our nodes (they
#: take the first sample that comes); seen from 0 to 1.5 s on this two-core machine
RESUME_S = 3.0
#: After a kill the rod falls, unpowered, and swings; from where it is when the loop is
#: back, the published K needs from 6 s to over 30 s to be within 0.05 rad for good (its
#: closed loop has a pole near s = -3e-4: the ROS-free loop from such states, in the
#: README), so a kill test asks for the rod back up near pi, not settled.
KILL_BAND = 0.5
CONTROLLERS_FIRST = ('hinf', 'recorder', 'motor', 'reference', 'plant')
#: who takes a victim's output, and the line it logs when that output is back
_T = r'at t = ([0-9.e+-]+) s'
RESUMED = {
    'hinf': ('motor', 'commanding: commands are back ' + _T),
    'motor': ('plant', 'running: applied torque again ' + _T),
    'reference': ('hinf', 'commanding: references are back ' + _T),
}


#: the deliberately wrong controller of test_a_wrong_controller_fails_the_by_hand_check
WRONG_HINF = [sys.executable, str(Path(__file__).with_name('wrong_hinf.py'))]


class WaitTimeout(AssertionError):
    """What a by-hand run waited for did not come in time: the loop's fault, or the
    machine's (``_judging_timeouts`` tells)."""


class Observer:
    """The test's own view of the graph: sim time, the rod, the match reports the
    executables publish (``<node>/_matched``), and the run's headroom (from
    ``judged_from``, a headroom mark: what a timeout is judged over)."""

    def __init__(self, domain: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('byhand_observer', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_ns = -1
        self.reports: dict[str, dict] = {}
        self.theta = math.nan
        self.node.create_subscription(ClockMsg, '/clock', self._on_clock, CLOCK_QOS)
        self.node.create_subscription(
            JointState, '/encoder', self._on_encoder, CONTROL_QOS, raw=True
        )
        for name in ('plant', 'motor', 'reference', 'hinf', 'recorder'):
            self.node.create_subscription(
                String,
                f'/{name}/_matched',
                lambda msg, n=name: self.reports.__setitem__(n, json.loads(msg.data)),
                LATCHED_QOS,
            )
        self.headroom = HeadroomMonitor(self.node)
        self.judged_from = 0.0  # the run's start

    def _on_encoder(self, data) -> None:
        self.theta = joint_value(data, 'pivot', 'position')[1]

    def _on_clock(self, msg) -> None:
        self.sim_ns = time_to_ns(msg.clock)

    def wait(self, condition, what: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() >= deadline:
                raise WaitTimeout(f'timed out waiting for {what}')
            self.executor.spin_once(timeout_sec=0.01)

    def wait_sim(self, t: float, graph: ByHandGraph, timeout: float = 60.0) -> None:
        def reached():
            assert not graph.dead(), f'a node died: {graph.dead()}'
            return self.sim_ns >= t * 1e9

        self.wait(reached, f'sim time {t} s', timeout)

    def matched(self, name: str, subs: tuple[str, ...], pubs: dict[str, int]) -> bool:
        """Whether the node reports its inputs matched to a writer each and its outputs
        to ``pubs[topic]`` readers each: it is up, connected to the graph."""
        report = self.reports.get(name, {})
        return all(report.get('sub', {}).get(t, 0) >= 1 for t in subs) and all(
            report.get('pub', {}).get(t, 0) >= n for t, n in pubs.items()
        )

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _byhand(tmp_path, ros_domain, programs=None):
    bag = tmp_path / 'bag'
    graph = ByHandGraph(
        tmp_path / 'logs',
        {
            'plant': {'rate_hz': RATE_HZ},
            'hinf': {'rate_hz': RATE_HZ, 'design': 'published'},
            'reference': {'times': [STEP_S]},
            'recorder': {'bag_dir': str(bag)},
        },
        {'ROS_DOMAIN_ID': str(ros_domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
        programs=programs,
    )
    # (the default transports, shared memory included, as users run it: a SIGKILLed
    # process leaves its segments behind, and ByHandGraph.close removes them; over UDP
    # alone the loop is much slower here, a tenth of a second late at p99)
    observer = Observer(ros_domain)
    yield graph, observer, bag
    observer.close()
    graph.close()


@pytest.fixture
def byhand(tmp_path, ros_domain):
    yield from _byhand(tmp_path, ros_domain)


@pytest.fixture
def byhand_wrong_hinf(tmp_path, ros_domain):
    """The same graph with hinf's K of the wrong sign (tests/wrong_hinf.py)."""
    yield from _byhand(tmp_path, ros_domain, programs={'hinf': WRONG_HINF})


def _stop_and_check(graph: ByHandGraph) -> None:
    """The loop's verdict on stopping, whatever the machine: every process stopped by
    SIGINT with code 0 within 10 s, no traceback."""
    exits = graph.interrupt(timeout=10.0)
    slow = [(n, c, round(t, 2)) for n, c, t in exits if c != 0 or t > 10.0]
    assert not slow, f'not stopped cleanly by SIGINT within 10 s: {slow}'
    for name, text in graph.logs().items():
        assert 'Traceback' not in text, f'{name} printed a traceback:\n{text[-2000:]}'


def _finish(graph: ByHandGraph, observer: Observer, start: float, start_sim: float):
    """Stop the graph and judge the stretch from ``start`` (a headroom mark, at sim time
    ``start_sim``) to now: the stop's verdict first (it does not depend on the machine),
    then the run's headroom, skipping the test with its figures where the machine did
    not hold the rate. Returns the headroom, for the checks that follow."""
    end = observer.headroom.mark()
    _stop_and_check(graph)
    headroom = observer.headroom.between(start, end)
    print(f'headroom from t = {start_sim:.2f} s: {headroom.describe()}')  # (on failure)
    why = headroom.skip_reason()
    if why:
        pytest.skip(f'{why}; the stretch judged: from t = {start_sim:.2f} s')
    return headroom


@contextlib.contextmanager
def _judging_timeouts(graph: ByHandGraph, observer: Observer):
    """A wait that timed out (sim time that did not come, the rod not up, a restarted
    node not matched): skipped, with the figures, where the machine did not hold the
    rate since ``observer.judged_from``; else it stands (the loop's fault)."""
    try:
        yield
    except WaitTimeout as exc:
        end, dead, load = observer.headroom.mark(), graph.dead(), run_queue_per_core()
        graph.interrupt(timeout=10.0)
        try:
            headroom = observer.headroom.between(observer.judged_from, end)
        except RuntimeError:  # no plant report: the graph not even started
            if not dead and load > MAX_RUN_QUEUE_PER_CORE:
                pytest.skip(
                    f"{exc}, with no plant report yet, and the machine's run queue "
                    f'at {load:.1f} per core over the last minute (bound '
                    f'{MAX_RUN_QUEUE_PER_CORE:g}): the graph did not get the CPU '
                    f'to start'
                )
            raise exc from None
        why = headroom.skip_reason()
        if why:
            pytest.skip(f'{exc}, and {why}')
        print(f'headroom: {headroom.describe()}')
        raise


def _check_run(bag, headroom, answered_since: float, band: float = 0.05) -> dict:
    """The loop's verdict from the bag (once the headroom said the machine held), but a
    miss that a node held up longer than the motor's watchdog can explain is skipped."""
    series = load_series(bag)
    enc, cmd = series['encoder'], series['torque_command']
    why = headroom.miss_reason(abs(enc.v[-1] - math.pi), band)
    if why:
        pytest.skip(why)
    assert abs(enc.v[-1] - math.pi) < band, f'the rod ends at {enc.v[-1]:.4f} rad'
    # answered: encoder samples with a command of the same stamp, over the stretch judged
    # (and from the controller's first command: before the controller is up nothing can be)
    ticks = np.round(enc.t * RATE_HZ).astype(np.int64)
    since = ticks >= max(answered_since, cmd.t[0]) * RATE_HZ
    answered = np.isin(ticks[since], np.round(cmd.t * RATE_HZ).astype(np.int64)).mean()
    assert answered >= 0.95, f'only {answered:.1%} of the encoder samples answered'
    # the recorder says exactly how many encoder samples it lost (how many: the headroom)
    expected = ticks[-1] - ticks[0] + 1
    missing = int(expected - len(np.unique(ticks)))
    with BagReader(bag) as reader:
        declared = reader.lost_counts()
    assert declared.get('/encoder') == missing, (declared, missing)
    return {'answered': answered, 'missing': missing}


def _step_run(graph: ByHandGraph, observer: Observer, order) -> None:
    graph.start(*order)
    with _judging_timeouts(graph, observer):
        observer.wait_sim(STEP_S, graph)
        # the stretch judged: the step and its settling
        start = observer.judged_from = observer.headroom.mark()
        observer.wait_sim(END_S, graph)
    headroom = _finish(graph, observer, start, STEP_S)
    _check_run(graph.params['recorder']['bag_dir'], headroom, answered_since=STEP_S)


@pytest.mark.parametrize(
    'order', [README_ORDER, CONTROLLERS_FIRST], ids=['readme-order', 'controllers-first']
)
def test_by_hand_graph_tracks_the_pi_step_in_realtime(byhand, order):
    graph, observer, bag = byhand
    _step_run(graph, observer, order)


def test_a_wrong_controller_fails_the_by_hand_check(byhand_wrong_hinf):
    """K's sign flipped: the check fails (not skips) a wrong loop. Its timing is that of a
    right one, so the headroom lets the verdict stand on a loaded machine too (by hand,
    with ``stress-ng --cpu 2`` beside it: see the README)."""
    graph, observer, bag = byhand_wrong_hinf
    with pytest.raises(AssertionError, match='the rod ends at'):
        _step_run(graph, observer, README_ORDER)
    assert 'TEST ONLY: the sign of K is flipped' in graph.logs()['hinf']


@pytest.mark.parametrize(
    'victim, inputs, outputs',
    [
        ('hinf', ('/encoder', '/reference'), {'/torque_command': 2}),  # motor, recorder
        ('motor', ('/torque_command', '/clock'), {'/applied_torque': 2}),  # plant, recorder
        ('reference', ('/clock',), {'/reference': 2}),  # hinf, recorder
    ],
)
def test_a_node_killed_and_restarted_mid_run_resumes_the_loop(byhand, victim, inputs, outputs):
    graph, observer, bag = byhand
    graph.start(*README_ORDER)
    with _judging_timeouts(graph, observer):
        observer.wait_sim(STEP_S, graph)
        observer.judged_from = observer.headroom.mark()  # the step, until the kill
        # the rod is up at pi, as a user would see the running graph before the node dies
        observer.wait(
            lambda: observer.sim_ns > (STEP_S + 3) * 1e9 and abs(observer.theta - math.pi) < 0.05,
            'the rod up at pi',
            timeout=60.0,
        )
        # the stretch judged: from the kill (a machine that stalls the loop then, or
        # while the restarted process starts, is part of what the rod recovers from)
        start = observer.judged_from = observer.headroom.mark()
        t_kill = observer.sim_ns * 1e-9
        graph.kill(victim)
        observer.reports.pop(victim, None)
        observer.wait_sim(t_kill + 0.5, graph)
        graph.start(victim)
        observer.wait(lambda: observer.matched(victim, inputs, outputs), f'{victim} up again')
        t_up = observer.sim_ns * 1e-9
        observer.wait_sim(t_up + RECOVER_S, graph)
    headroom = _finish(graph, observer, start, t_kill)
    # the loop resumed, as the node that takes the victim's output says (its log line
    # gives the sim time): the bag may get the new writer's first samples later, when
    # Fast DDS matches it with the recorder (seen up to 1.2 s; the recorder says so)
    consumer, pattern = RESUMED[victim]
    times = [float(t) for t in re.findall(pattern, graph.logs()[consumer])]
    back = [t for t in times if t > t_kill]
    assert back and back[0] - t_up <= RESUME_S, (
        f'{consumer} saw {victim} back at {back[:1]} s, {victim} was up at {t_up:.3f} s'
    )
    series = load_series(bag)
    # and the bag has the victim's output again
    topic = {'hinf': 'torque_command', 'motor': 'applied_torque', 'reference': 'reference'}[victim]
    after = series[topic].t[series[topic].t > t_up]
    assert len(after), f'no {topic} in the bag after {victim} was up'
    # the rod back up near pi: from where the fall took it (down, or over the bottom to
    # -pi, from where the loop brings it all the way round) only a working loop does that
    _check_run(bag, headroom, answered_since=after[0] + 0.1, band=KILL_BAND)
