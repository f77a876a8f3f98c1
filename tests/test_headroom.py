"""The by-hand run's headroom (``tools.byhand.HeadroomMonitor``, ``RunHeadroom``), from
the reports every node publishes on /diagnostics: the stretch between two marks, the
counters of a node restarted in it, and the skip reason a test passes on. ROS-free
apart from the message types: reports are handed to the monitor as a subscription
would, on a fake clock."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from aeropend_control.tools.byhand import HeadroomMonitor
from aeropend_msgs_util.loopstats import LoopStats

MS = 1_000_000
RATE = 250.0
PERIOD = 4 * MS


class FakeNode:
    def create_subscription(self, *args):
        return None


class Clock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def status(name: str, **values) -> DiagnosticStatus:
    return DiagnosticStatus(name=name, values=[KeyValue(key=k.replace('_', ' '), value=str(v))
                                               for k, v in values.items()])


class Run:
    """A plant answering every sample ``latency`` late, a controller, a recorder: one
    report from each per second of the fake clock, as the nodes send them."""

    def __init__(self) -> None:
        self.clock = Clock()
        self.monitor = HeadroomMonitor(FakeNode(), clock=self.clock)
        self.stats, self.k, self.skipped = LoopStats(), 0, 0.0
        self.hinf = {'answered': 0, '/encoder admitted': 0}
        self.dropped = self.lost = 0

    def second(self, latency_ns: int = PERIOD, dropped: int = 0, lost: int = 0,
               skip: float = 0.0, wall: float = 1.0) -> None:
        for _ in range(int(RATE)):
            self.stats.published_sample(self.k, self.k * PERIOD)
            self.stats.answered(self.k, self.k + latency_ns // PERIOD,
                                self.k * PERIOD + latency_ns)
            self.k += 1
        self.skipped += skip
        self.hinf['answered'] += int(RATE) - dropped
        self.hinf['/encoder admitted'] += int(RATE)
        self.dropped += dropped
        self.lost += lost
        self.clock.t += wall
        loop = {f'loop {k}': v for k, v in self.stats.snapshot().items()}
        self.monitor._on(DiagnosticArray(status=[
            DiagnosticStatus(name='/plant', values=[KeyValue(key=k, value=str(v)) for k, v in {
                't': self.k / RATE, 'rate': RATE, 'late ticks': 0,
                'sim time skipped': self.skipped, **loop}.items()]),
            DiagnosticStatus(name='/hinf', values=[KeyValue(key=k, value=str(v)) for k, v in {
                **self.hinf, **({'/encoder dropped (late)': self.dropped}
                                if self.dropped else {})}.items()]),
            DiagnosticStatus(name='/recorder', values=[
                KeyValue(key='messages', value=str(self.k * 6)),
                KeyValue(key='/encoder lost', value=str(self.lost))]),
            DiagnosticStatus(name='/motor', values=[
                KeyValue(key='commands', value=str(self.k)),
                KeyValue(key='watchdog trips', value='1')])]))

    def restart_hinf(self) -> None:
        self.hinf = {'answered': 0, '/encoder admitted': 0}
        self.dropped = 0


def test_a_stretch_that_kept_up_lets_the_verdict_stand():
    run = Run()
    for _ in range(3):
        run.second(latency_ns=40 * PERIOD)   # start-up, late: before the stretch
    start = run.monitor.mark()
    for _ in range(10):
        run.second(latency_ns=PERIOD, dropped=2, lost=1)
    h = run.monitor.between(start, run.monitor.mark())
    assert run.monitor.plant() == '/plant'
    assert (h.loop.samples, h.loop.sim_s, h.wall_s) == (2500, 10.0, 10.0)
    assert h.sim_per_wall == 1.0
    assert (h.dropped_late, h.recorder_lost, h.watchdog_trips) == (20, 10, 0)
    assert h.loop.p50_ms == pytest.approx(4.0, rel=0.05)
    assert h.shortfall() == [] and h.skip_reason() is None
    # the whole run has the start-up in it: 160 ms late, past the fail-safes, for 3 of 13 s
    whole = run.monitor.between(0.0, run.monitor.mark())
    assert whole.loop.samples == 3250 and whole.shortfall() == [
        '23.1% of the torques came over 100 ms after their sample (bound 5%)']


def test_a_stretch_the_machine_did_not_hold_is_a_skip_with_its_figures():
    run = Run()
    run.second()
    start = run.monitor.mark()
    for _ in range(4):
        run.second(latency_ns=30 * PERIOD, dropped=20, wall=1.2)   # behind, and slower
    run.second(skip=0.6, wall=1.6)
    h = run.monitor.between(start, run.monitor.mark())
    why = h.skip_reason()
    assert why.startswith('the machine could not hold 250 Hz: the plant stalled and '
                          'skipped 0.600 s of sim time; the median torque came 12')
    assert 'sim time kept 0.781 of wall time (bound 0.9)' in why
    assert 'the controller dropped 6.4% of the encoder samples as late (bound 5%)' in why
    assert why.endswith('80 encoder samples dropped as late, 0 lost by the recorder; '
                        '0 watchdog trips)')


def test_a_node_restarted_in_the_stretch_counts_from_zero_again():
    """A kill test: the controller's counters restart with its new process."""
    run = Run()
    for _ in range(5):
        run.second(dropped=3)                 # 15 dropped before the stretch
    start = run.monitor.mark()
    for _ in range(3):
        run.second(dropped=4)                 # 12 in the old process
    run.restart_hinf()
    run.clock.t += 2.0                        # the restart: no reports from hinf
    for _ in range(4):
        run.second(dropped=5)                 # 20 in the new one
    h = run.monitor.between(start, run.monitor.mark())
    assert h.dropped_late == 32


def test_no_plant_report_is_said():
    monitor = HeadroomMonitor(FakeNode(), clock=Clock())
    with pytest.raises(RuntimeError, match='no plant has reported its loop'):
        monitor.between(0.0, 100.0)
