"""Whether the machine keeps a realtime loop's rate (``loopstats.LoopHeadroom``), and the
plant saying so once, plainly, when it does not (issue 26: at 1 kHz on a busy 2-core
machine 91-98 % of the periods were late and the rod never held pi, while the nodes
logged a stream of late and unpowered lines and no advice).

The plant's pacing is driven by a fake wall clock: each test steps it period by period
and answers the samples itself, as late as it likes, so what the plant sees is exactly
known; nothing waits on real time."""

from __future__ import annotations

import math

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from aeropend_msgs_util.loopstats import (
    FAIL_SAFE_S,
    MAX_ANSWER_S,
    MAX_P50_PERIODS,
    LoopHeadroom,
    LoopStats,
)
from aeropend_plant.nodes.plant_node import KEEP_UP_WINDOW_S, PlantNode

from inprocess import params

MS = 1_000_000


# -- LoopHeadroom (ROS-free) -----------------------------------------------------------


def _values(stats: LoopStats, t: float, rate: float, late_ticks=0, skipped=0.0) -> dict:
    """The plant's diagnostics values as a DiagnosticStatus carries them (strings)."""
    return {
        't': str(t),
        'rate': str(rate),
        'late ticks': str(late_ticks),
        'sim time skipped': str(skipped),
        **{f'loop {k}': str(v) for k, v in stats.snapshot().items()},
    }


def _run(stats: LoopStats, k0: int, n: int, latency_ns: int, period_ns: int) -> None:
    for k in range(k0, k0 + n):
        stats.published_sample(k, k * period_ns)
        stats.answered(k, k + latency_ns // period_ns, k * period_ns + latency_ns)


def test_headroom_of_a_stretch_is_the_difference_of_two_snapshots():
    stats, period = LoopStats(), MS
    _run(stats, 0, 3000, 40 * MS, period)  # start-up: 40 periods late
    since = _values(stats, 3.0, 1000.0, late_ticks=7, skipped=0.5)
    _run(stats, 3000, 2000, 2 * MS + MS // 2, period)  # then 2.5 periods late
    now = _values(stats, 5.0, 1000.0, late_ticks=9, skipped=0.5)
    h = LoopHeadroom.between(since, now)
    assert (h.rate_hz, h.sim_s, h.samples, h.late_ticks, h.skipped_s) == (
        1000.0,
        2.0,
        2000,
        2,
        0.0,
    )
    assert h.late_fraction == 1.0
    # (a percentile is its 5 % bin's upper edge)
    assert 2.5 <= h.p50_ms <= 2.5 * 1.05 and 2.5 <= h.p99_ms <= 2.5 * 1.05
    assert h.shortfall() == []
    # over the whole run, the start-up's 40 periods are the median: not keeping up
    whole = LoopHeadroom.between(None, now)
    assert whole.samples == 5000 and whole.skipped_s == 0.5
    reasons = whole.shortfall()
    assert len(reasons) == 2
    assert reasons[0] == 'the plant stalled and skipped 0.500 s of sim time'
    assert reasons[1].startswith('the median torque came 4') and '(4' in reasons[1]
    assert whole.shortfall(stalls=False) == reasons[1:]
    assert whole.describe().startswith(
        '5000 samples at 1000 Hz over 5.0 s: 100% of periods late, sensor to actuator p50 4'
    )
    assert whole.longest_ms == pytest.approx(40, rel=0.05) and whole.fail_safe_fraction == 0


@pytest.mark.parametrize(
    'latency_ms, late', [(MAX_P50_PERIODS * 4 * 0.9, False), (MAX_P50_PERIODS * 4 * 1.1, True)]
)
def test_the_median_bound_is_in_periods(latency_ms, late):
    """At 250 Hz the bound is 5 periods, 20 ms."""
    stats, period = LoopStats(), 4 * MS
    _run(stats, 0, 1000, int(latency_ms * MS), period)
    h = LoopHeadroom.between(None, _values(stats, 4.0, 250.0))
    assert bool(h.shortfall()) is late


@pytest.mark.parametrize(
    'late, latency_s, says',
    [
        (20, FAIL_SAFE_S * 1.5, None),  # 2 % past the fail-safes: a hiccup
        (
            60,
            FAIL_SAFE_S * 1.5,
            '6.0% of the torques came over 100 ms after their sample (bound 5%)',
        ),
        (1, MAX_ANSWER_S * 1.2, 'a torque came 6'),  # one stall longer than the rod stands
    ],
)
def test_a_late_tail_beyond_the_fail_safes_is_a_shortfall(late, latency_s, says):
    stats, period = LoopStats(), MS
    _run(stats, 0, 1000 - late, MS, period)
    _run(stats, 1000 - late, late, int(latency_s * 1e9), period)
    h = LoopHeadroom.between(None, _values(stats, 1.0, 1000.0))
    assert h.p50_ms < 1.1 and h.longest_ms >= latency_s * 1e3
    assert h.fail_safe_fraction == pytest.approx(late / 1000)
    reasons = h.shortfall()
    if says is None:
        assert reasons == []
    else:
        assert len(reasons) == 1 and reasons[0].startswith(says), reasons
        assert h.shortfall(tail=False) == []  # (what the plant warns of: the median)


def test_no_torque_at_all_is_not_judged_a_slow_machine():
    stats = LoopStats()
    for k in range(1000):
        stats.published_sample(k, k * MS)
    h = LoopHeadroom.between(None, _values(stats, 1.0, 1000.0))
    assert h.p50_ms is None and h.late_fraction == 1.0 and h.shortfall() == []


# -- the plant -------------------------------------------------------------------------


class FakeWall:
    """The plant's steady clock, moved by the test."""

    class _Time:
        def __init__(self, ns: int) -> None:
            self.nanoseconds = ns

    def __init__(self) -> None:
        self.ns = 10**12

    def now(self):
        return self._Time(self.ns)


class Lines:
    """Stands in for the plant's logger: what it warns."""

    def __init__(self, logger) -> None:
        self.logger, self.warnings = logger, []

    def warning(self, text: str) -> None:
        self.warnings.append(text)

    def __getattr__(self, name):
        return getattr(self.logger, name)


@pytest.fixture
def plant(context):
    node = PlantNode(context=context, parameter_overrides=params(mode='realtime', rate_hz=1000.0))
    node.wall = FakeWall()
    lines = Lines(node.get_logger())
    node.get_logger = lambda: lines
    node._supervise()  # starts it: sample 0 at the fake wall's time
    assert node.started
    yield node, lines
    node.destroy_node()


def _drive(plant: PlantNode, seconds: float, lag: int | None) -> None:
    """Step the fake wall period by period; each new sample's torque answers the sample
    ``lag`` periods back (None: no torque at all), as a motor that far behind would."""
    for _ in range(int(round(seconds * 1000))):
        plant.wall.ns += plant.dt_ns
        plant._realtime_tick()
        if lag is not None and plant.k >= lag:
            plant._on_torque((plant.k - lag) * plant.dt_ns, 0.0)
        plant._supervise()


def _said(lines: Lines) -> list[str]:
    return [w for w in lines.warnings if w.startswith('this machine is not keeping up')]


def test_the_plant_says_once_that_the_machine_does_not_keep_up(plant):
    plant, lines = plant
    assert plant._diagnostic_values()['keeping up'] == 'not judged yet'
    _drive(plant, KEEP_UP_WINDOW_S + 1, lag=1)  # answered a period late: as designed
    assert plant.keeping_up == [] and plant._diagnostic_values()['keeping up'] == 'yes'
    assert _said(lines) == []
    # a loaded machine: every torque 30 periods late (the p50 was 27-65 ms)
    _drive(plant, KEEP_UP_WINDOW_S + 1, lag=30)
    said = _said(lines)
    assert len(said) == 1, lines.warnings
    assert said[0].startswith(
        'this machine is not keeping up with this graph at 1000 Hz: '
        'over the last 5 s, the median torque came 3'
    )
    assert said[0].endswith(
        'periods; bound 5), 100% of periods late. 1 node in the graph, '
        'this plant in a process of its own: each period wakes up every '
        'process of the loop. Try rate_hz:=250 for the plant and the '
        'controller, or the one-process graph executable (ros2 run '
        'aeropend_control graph).'
    )
    assert plant._diagnostic_values()['keeping up'].startswith('no: the median torque came')
    assert plant._diagnostic_message() == 'running; not keeping up at 1000 Hz'
    # it goes on: said once, not again (diagnostics keep saying it)
    _drive(plant, 2 * KEEP_UP_WINDOW_S, lag=30)
    assert len(_said(lines)) == 1 and plant.keeping_up
    # the machine keeps up again: diagnostics follow
    _drive(plant, KEEP_UP_WINDOW_S + 1, lag=1)
    assert plant.keeping_up == [] and plant._diagnostic_message() == 'running'
    assert len(_said(lines)) == 1
    assert plant.skipped_ns == 0 and plant.late_ticks == 0
    assert math.isclose(plant.t_ns / 1e9, 5 * KEEP_UP_WINDOW_S + 3, abs_tol=0.01)


def test_a_missing_motor_is_not_called_a_slow_machine(plant):
    plant, lines = plant
    _drive(plant, KEEP_UP_WINDOW_S + 2, lag=None)
    assert plant.keeping_up is None and _said(lines) == []
    assert plant._diagnostic_values()['keeping up'] == 'not judged yet'


def test_in_one_process_the_advice_is_a_lower_rate(plant, context):
    """In the graph executable (nodes sharing the plant's executor) the one-process
    advice is already taken: what is left is the rate."""
    plant, lines = plant
    other = rclpy.create_node('motor', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(plant)
    executor.add_node(other)
    try:
        _drive(plant, KEEP_UP_WINDOW_S + 1, lag=30)
        said = _said(lines)
        assert len(said) == 1 and said[0].endswith(
            '100% of periods late. 2 nodes share this process already: try rate_hz:=250 '
            'for the plant and the controller.'
        )
    finally:
        executor.shutdown()
        other.destroy_node()


def test_a_stalled_plant_counts_how_far_it_caught_up(plant):
    """The loop is open while the plant is held up (the rod runs on the held torque):
    a catch-up over the motor's watchdog is counted by how long it was."""
    plant, lines = plant
    _drive(plant, 0.5, lag=1)
    plant.wall.ns += 120 * MS  # held up 120 ms: 121 samples due at once
    _drive(plant, 0.1, lag=1)
    values = plant._diagnostic_values()
    # (MAX_BURST = 50 samples a tick: the ticks found it 120, 70 and 20 ms behind)
    assert (
        values['late ticks'],
        values['caught up over 50 ms'],
        values['caught up over 100 ms'],
    ) == (3, 2, 1)
    assert 'caught up over 200 ms' not in values and plant.skipped_ns == 0


def test_an_input_counts_the_samples_that_reached_it_late(context):
    """Every guarded input counts samples by how late they arrived (wall time from their
    publication), apart from its refusals."""
    import time

    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from aeropend_msgs_util.runtime.inputs import GuardedInput
    from aeropend_msgs_util.runtime.messages import joint_state
    from aeropend_msgs_util.runtime.qos import CONTROL_QOS

    node = rclpy.create_node('lags', context=context)
    try:
        got, stamps = [], iter(range(1, 100))
        inp = GuardedInput(
            node,
            JointState,
            'encoder',
            CONTROL_QOS,
            read=lambda d: (next(stamps) * MS, 0.0, None),
            on_sample=lambda *s: got.append(s),
        )
        data = serialize_message(joint_state(0, position=[0.0]))
        for seq, late_ms in enumerate((1, 60, 300, 700), start=1):
            inp._admit(
                data,
                {
                    'source_timestamp': time.time_ns() - late_ms * MS,
                    'publication_sequence_number': seq,
                },
                deliver=True,
            )
        counters = inp.counters()
        assert {k: v for k, v in counters.items() if 'late' in k} == {
            '/encoder arrived over 50 ms late': 3,
            '/encoder arrived over 100 ms late': 2,
            '/encoder arrived over 200 ms late': 2,
            '/encoder arrived over 500 ms late': 1,
        }
        assert inp.tally.total() == 0 and len(got) == 4  # taken, late or not
    finally:
        node.destroy_node()
