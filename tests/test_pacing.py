"""The plant's pacing without ROS: realtime steps with the wall clock (bursts, skips), the
held torque and its timeout, lockstep's stall on zero torque, and the states as an Enum
(golden values: what plant_node did)."""

import pytest

from aeropend_plant.pacing import (
    MAX_BEHIND_S,
    MAX_BURST,
    WARN_STATES,
    Change,
    HeldTorque,
    LockstepPacer,
    PlantState,
    RealtimePacer,
    Tick,
)

MS = 1_000_000


def test_the_states_are_the_words_the_plant_says():
    """The values are what diagnostics and the log show (tests and users read them)."""
    assert [str(s) for s in PlantState] == [
        'waiting to start',
        'running',
        'unpowered: no applied torque',
        'stalled: stepping on zero torque',
    ]
    assert PlantState.UNPOWERED == 'unpowered: no applied torque'  # (a str)
    assert f'{PlantState.RUNNING}; not keeping up' == 'running; not keeping up'
    assert [s for s in PlantState if s.warns] == list(WARN_STATES)


def test_realtime_steps_one_sample_per_period_of_wall_time():
    pacer = RealtimePacer(MS)
    pacer.start(5 * MS)  # sample 0 at wall 5 ms
    assert pacer.tick(5 * MS + MS // 2, 0) == Tick(0)  # not due yet
    assert pacer.tick(6 * MS, 0) == Tick(1)
    assert pacer.tick(6 * MS, 1) == Tick(0)
    assert pacer.late_ticks == 0


def test_a_late_tick_catches_up_in_bursts():
    """Held up 120 ms at 1 kHz: 121 samples due, MAX_BURST = 50 a tick (as in
    test_keeping_up: ticks that find it 120, 70 and 20 ms behind)."""
    assert MAX_BURST == 50
    pacer = RealtimePacer(MS)
    k, ticks = 0, []
    wall = 121 * MS
    while (tick := pacer.tick(wall, k)).steps:
        ticks.append(tick)
        k += tick.steps
    assert [(t.steps, t.catch_up_ns) for t in ticks] == [
        (50, 120 * MS),
        (50, 70 * MS),
        (21, 20 * MS),
    ]
    assert k == 121 and pacer.late_ticks == 3 and pacer.skipped_ns == 0


def test_a_stall_over_max_behind_skips_sim_time():
    """A suspended process: 0.6 s behind at 1 kHz steps one sample and skips 599 ms."""
    assert MAX_BEHIND_S == 0.5
    pacer = RealtimePacer(MS)
    assert pacer.tick(600 * MS, 0) == Tick(1, 599 * MS, 599 * MS)
    assert (pacer.skipped_ns, pacer.t0_wall_ns, pacer.late_ticks) == (599 * MS, 599 * MS, 1)
    assert pacer.tick(601 * MS, 1) == Tick(1)  # on time again from there
    # exactly MAX_BEHIND_S behind is caught up, not skipped
    assert RealtimePacer(MS).tick(500 * MS, 0) == Tick(50, 499 * MS, 0)


def test_the_held_torque_drops_to_zero_after_the_timeout():
    held = HeldTorque(100 * MS)
    assert held.offer(10 * MS, 0.3, 20 * MS) and (held.tau, held.stamp) == (0.3, 10 * MS)
    assert held.offer(5 * MS, 0.9, 20 * MS) and held.tau == 0.3  # an older one: not held
    assert not held.offer(10 * MS, 0.2, 111 * MS)  # stale: older than the timeout
    assert held.follow(110 * MS, PlantState.RUNNING) is None  # 100 ms: still held
    assert held.tau == 0.3
    assert held.follow(111 * MS, PlantState.RUNNING) == Change(
        PlantState.UNPOWERED, 'none since t = 0.01 s'
    )
    assert held.tau == 0.0 and held.lost
    assert held.follow(112 * MS, PlantState.UNPOWERED) is None  # (said once)
    assert held.offer(112 * MS, 0.1, 112 * MS)
    assert held.follow(112 * MS, PlantState.UNPOWERED) == Change(
        PlantState.RUNNING, 'applied torque again at t = 0.112 s'
    )


def test_a_motor_that_never_answered_is_none_yet():
    held = HeldTorque(100 * MS)
    assert held.follow(101 * MS, PlantState.RUNNING) == Change(PlantState.UNPOWERED, 'none yet')
    assert held.offer(101 * MS, 0.0, 101 * MS)  # 0 N m is a motor that is there
    assert held.follow(101 * MS, PlantState.UNPOWERED) == Change(
        PlantState.RUNNING, 'applied torque from t = 0.101 s'
    )


@pytest.mark.parametrize('stamp, t_ns, steps', [(5 * MS, 5 * MS, True), (4 * MS, 5 * MS, False)])
def test_lockstep_steps_on_the_torque_of_its_current_sample_only(stamp, t_ns, steps):
    assert LockstepPacer.steps_on(stamp, t_ns) is steps


def test_lockstep_stalls_once_no_torque_came_within_the_timeout():
    pacer = LockstepPacer(1.0)
    pacer.published(100.0)
    assert pacer.supervise(101.0, 7 * MS, PlantState.RUNNING) is None
    assert pacer.supervise(101.25, 7 * MS, PlantState.RUNNING) == Change(
        PlantState.STALLED,
        'no applied torque for t = 0.007 s within 1.25 s (fail-safe) until one comes',
    )
    assert pacer.supervise(105.0, 7 * MS, PlantState.STALLED) is None  # (said once)
