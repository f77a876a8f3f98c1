"""The by-hand run's headroom (``aeropend_bringup.byhand.HeadroomMonitor``, ``RunHeadroom``), from
the reports every node publishes on /diagnostics: the stretch between two marks, the
counters of a node restarted in it, and the skip reason a test passes on. ROS-free
apart from the message types: reports are handed to the monitor as a subscription
would, on a fake clock."""

from __future__ import annotations

import dataclasses
import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from aeropend_bringup.byhand import STALL_MISS_RAD, HeadroomMonitor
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
    return DiagnosticStatus(
        name=name,
        values=[KeyValue(key=k.replace('_', ' '), value=str(v)) for k, v in values.items()],
    )


class Run:
    """A plant answering every sample ``latency`` late, a controller, a recorder: one
    report from each per second of the fake clock, as the nodes send them."""

    def __init__(self) -> None:
        self.clock = Clock()
        self.monitor = HeadroomMonitor(FakeNode(), clock=self.clock)
        self.stats, self.k, self.skipped = LoopStats(), 0, 0.0
        self.hinf = {'answered': 0, '/encoder admitted': 0}
        self.dropped = self.lost = 0

    def second(
        self,
        latency_ns: int = PERIOD,
        dropped: int = 0,
        lost: int = 0,
        skip: float = 0.0,
        wall: float = 1.0,
    ) -> None:
        for _ in range(int(RATE)):
            self.stats.published_sample(self.k, self.k * PERIOD)
            self.stats.answered(
                self.k, self.k + latency_ns // PERIOD, self.k * PERIOD + latency_ns
            )
            self.k += 1
        self.skipped += skip
        self.hinf['answered'] += int(RATE) - dropped
        self.hinf['/encoder admitted'] += int(RATE)
        self.dropped += dropped
        self.lost += lost
        self.clock.t += wall
        loop = {f'loop {k}': v for k, v in self.stats.snapshot().items()}
        self.monitor._on(
            DiagnosticArray(
                status=[
                    DiagnosticStatus(
                        name='/plant',
                        values=[
                            KeyValue(key=k, value=str(v))
                            for k, v in {
                                't': self.k / RATE,
                                'rate': RATE,
                                'late ticks': 0,
                                'sim time skipped': self.skipped,
                                **loop,
                            }.items()
                        ],
                    ),
                    DiagnosticStatus(
                        name='/hinf',
                        values=[
                            KeyValue(key=k, value=str(v))
                            for k, v in {
                                **self.hinf,
                                **(
                                    {'/encoder dropped (late)': self.dropped}
                                    if self.dropped
                                    else {}
                                ),
                            }.items()
                        ],
                    ),
                    DiagnosticStatus(
                        name='/recorder',
                        values=[
                            KeyValue(key='messages', value=str(self.k * 6)),
                            KeyValue(key='/encoder lost', value=str(self.lost)),
                        ],
                    ),
                    DiagnosticStatus(
                        name='/motor',
                        values=[
                            KeyValue(key='commands', value=str(self.k)),
                            KeyValue(key='watchdog trips', value='1'),
                        ],
                    ),
                ]
            )
        )

    def restart_hinf(self) -> None:
        self.hinf = {'answered': 0, '/encoder admitted': 0}
        self.dropped = 0


def test_a_stretch_that_kept_up_lets_the_verdict_stand():
    run = Run()
    for _ in range(3):
        run.second(latency_ns=40 * PERIOD)  # start-up, late: before the stretch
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
        '23.1% of the torques came over 100 ms after their sample (bound 5%)'
    ]


def test_a_stretch_the_machine_did_not_hold_is_a_skip_with_its_figures():
    run = Run()
    run.second()
    start = run.monitor.mark()
    for _ in range(4):
        run.second(latency_ns=30 * PERIOD, dropped=20, wall=1.2)  # behind, and slower
    run.second(skip=0.6, wall=1.6)
    h = run.monitor.between(start, run.monitor.mark())
    why = h.skip_reason()
    assert why.startswith(
        'the machine could not hold 250 Hz: the plant stalled and '
        'skipped 0.600 s of sim time; the median torque came 12'
    )
    assert 'sim time kept 0.781 of wall time (bound 0.9)' in why
    assert 'the controller dropped 6.4% of the encoder samples as late (bound 5%)' in why
    assert why.endswith(
        '80 encoder samples dropped as late, 0 lost by the recorder; 0 watchdog trips)'
    )


def test_a_node_restarted_in_the_stretch_counts_from_zero_again():
    """A kill test: the controller's counters restart with its new process."""
    run = Run()
    for _ in range(5):
        run.second(dropped=3)  # 15 dropped before the stretch
    start = run.monitor.mark()
    for _ in range(3):
        run.second(dropped=4)  # 12 in the old process
    run.restart_hinf()
    run.clock.t += 2.0  # the restart: no reports from hinf
    for _ in range(4):
        run.second(dropped=5)  # 20 in the new one
    h = run.monitor.between(start, run.monitor.mark())
    assert h.dropped_late == 32


def test_no_plant_report_is_said():
    monitor = HeadroomMonitor(FakeNode(), clock=Clock())
    with pytest.raises(RuntimeError, match='no plant has reported its loop'):
        monitor.between(0.0, 100.0)


# -- how far a stall can leave the rod (aeropend_bringup.byhand.STALL_MISS_RAD) -------------------


def _stalled_pi_step(t0: float, stall_s: float, t_end: float = 9.0) -> float:
    """The ROS-free loop at 250 Hz (the nonlinear rod, feedback linearization and the
    published K, the motor's allocation), the π step at 0, and the controller held up
    for ``stall_s`` from ``t0``: no command meanwhile, the motor holding the last one
    for its 50 ms watchdog (plus a period), then off; anti-windup as the node
    (limited once three samples in a row fell short by over 0.01 N m). Returns
    |theta - pi| at ``t_end``."""
    from aeropend_control import hinf
    from aeropend_control.simulation.closed_loop import actuator_for
    from aeropend_plant.model import Pendulum
    from aeropend_plant.rig import load_rig

    rig, dt = load_rig('breganon2021'), 1 / 250
    apply = actuator_for(rig)
    rod = Pendulum(rig)
    loop = hinf.FeedbackLinearizedHinf(hinf.published_design(), rig.k_g, dt)
    u, last_command, short, limited = 0.0, 0.0, 0, 0
    for k in range(int(round(t_end / dt))):
        t = k * dt
        stalled = t0 <= t < t0 + stall_s
        if not stalled:
            u, last_command = loop.command(rod.theta, math.pi, limited), t
        tau = apply(u) if t - last_command <= 0.05 + dt else 0.0
        if not stalled:
            short = short + 1 if u - tau > 0.01 else 0
            limited = 1 if short >= 3 else 0
        rod.advance(tau, dt)
    return abs(rod.theta - math.pi)


@pytest.mark.parametrize(
    'bound_ms, stall_s, t0, worst',
    [(50, 0.1, 0.65, 0.0962), (100, 0.2, 0.65, 0.2883), (200, 0.5, 0.68, 0.9225)],
)
def test_a_stall_leaves_the_rod_at_most_what_the_headroom_allows(bound_ms, stall_s, t0, worst):
    """The worst start of each stall (found over the first 8 s, every 50 ms, then every
    10 ms around it), recomputed:
    within what a miss may be for a stall over the bound, and near it (the allowance is
    not loose)."""
    error = _stalled_pi_step(t0, stall_s)
    assert error == pytest.approx(worst, abs=1e-3)
    assert 0.75 * STALL_MISS_RAD[bound_ms] < error < STALL_MISS_RAD[bound_ms]


def test_a_node_held_up_less_than_the_watchdog_leaves_the_loop_within_its_band():
    assert _stalled_pi_step(0.0, 0.0) < 0.005  # the run as it should be
    assert _stalled_pi_step(0.80, 0.06) < 0.03  # 60 ms at its worst moment


def test_a_miss_is_skipped_only_as_far_as_the_stall_explains_it():
    run = Run()
    run.second()
    start = run.monitor.mark()
    run.second()
    h = run.monitor.between(start, run.monitor.mark())
    assert h.stalled_ms == 0 and h.miss_reason(0.08, 0.05) is None  # nothing held up
    held = dataclasses.replace(h, stalled_ms=100, held_up=3)
    assert held.miss_reason(0.03, 0.05) is None  # no miss
    assert held.miss_reason(0.2, 0.05).startswith(
        'the rod ends 0.200 rad from its target (band 0.05), and the machine held a node '
        'up over 100 ms (3 samples taken over 50 ms late): a stall that long can leave it '
        "up to 0.35 rad off, so this miss is not the loop's to judge"
    )
    assert held.miss_reason(0.5, 0.05) is None  # the loop's
    assert held.miss_reason(47.0, 0.05) is None  # K's sign flipped


def test_two_controllers_beside_a_selector_are_not_twice_late():
    """A swap graph: each controller answers every sample; the headroom takes the one
    that dropped most, not their sum."""
    run = Run()
    run.second()
    start = run.monitor.mark()
    run.second(dropped=10)
    switched = DiagnosticStatus(
        name='/switched',
        values=[
            KeyValue(key='answered', value='240'),
            KeyValue(key='/encoder admitted', value='250'),
            KeyValue(key='/encoder dropped (late)', value='4'),
        ],
    )
    run.monitor._on(DiagnosticArray(status=[switched]))
    h = run.monitor.between(start, run.monitor.mark())
    assert h.dropped_late == 10
