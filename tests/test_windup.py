"""Anti-windup's shortfall detection without ROS: a shortfall of the applied torque that
persists WINDUP_SAMPLES samples, and what the rod got for a controller's last sample in
lockstep and in realtime (golden values: what controller_node did)."""

import pytest

from aeropend_control.sampling import NEVER, ON_ITS_WAY, Awaited
from aeropend_control.windup import (
    WINDUP_SAMPLES,
    AppliedNow,
    ShortfallDetector,
    applied_lockstep,
    applied_realtime,
)

MS = 1_000_000
STALL_NS = 100 * MS


def _run(detector: ShortfallDetector, pairs) -> list[int]:
    return [detector.update(c, a) for c, a in pairs]


def test_a_saturated_motor_limits_after_three_samples_in_a_row():
    """Commanded 2 N m, the motor gives 0.5: from the third sample on, limited +1."""
    assert WINDUP_SAMPLES == 3
    assert _run(ShortfallDetector(0.01), [(2.0, 0.5)] * 5) == [0, 0, 1, 1, 1]
    # the other way (the rod got more than commanded): -1
    assert _run(ShortfallDetector(0.01), [(-2.0, -0.5)] * 3) == [0, 0, -1]


def test_one_short_answer_is_not_a_shortfall():
    """The motor's fail-safe zeros share their stamps with commands around a restart."""
    d = ShortfallDetector(0.01)
    assert _run(d, [(1.0, 0.0), (1.0, 1.0), (1.0, 0.0), (1.0, 0.0)]) == [0, 0, 0, 0]
    assert d.run == 2  # (the third in a row would act)
    # a change of direction starts the run over
    assert _run(d, [(-1.0, 0.0), (-1.0, 0.0), (-1.0, 0.0)]) == [0, 0, -1]


def test_the_tolerance_is_the_dead_band():
    d = ShortfallDetector(0.01)
    assert _run(d, [(0.5, 0.495)] * 4) == [0] * 4  # 5 mN m short: within it
    d.tolerance = 0.004  # (windup_tolerance changed at runtime)
    assert _run(d, [(0.5, 0.495)] * 3) == [0, 0, 1]
    d.reset()
    assert (d.direction, d.run) == (0, 0)


def test_the_applied_torque_of_our_last_sample_in_lockstep():
    last = 10 * MS
    kw = dict(motor_in_graph=True, motor_answered=True)
    assert applied_lockstep({last: 0.3}, last, last, 1, **kw) == Awaited.came(0.3)
    assert applied_lockstep({}, last, last, 1, **kw) is ON_ITS_WAY
    # the plant stepped on without it (a later sample came): the rod got nothing
    assert applied_lockstep({}, last, 11 * MS, 2, **kw) == Awaited.came(0.0)
    assert applied_lockstep({11 * MS: 0.2}, last, 11 * MS, 1, **kw) == Awaited.came(0.0)
    # the motor is gone (it answered before): nothing; no motor ever: not known
    gone = dict(motor_in_graph=False, motor_answered=True)
    assert applied_lockstep({}, last, last, 1, **gone) == Awaited.came(0.0)
    never = dict(motor_in_graph=False, motor_answered=False)
    assert applied_lockstep({}, last, last, 1, **never) is NEVER


def test_realtime_takes_the_newest_applied_torque_until_a_stall():
    applied = {8 * MS: 0.1, 9 * MS: 0.2, 12 * MS: 0.9}  # (12 ms: after our last sample)
    assert applied_realtime(applied, 10 * MS, 0, STALL_NS) == AppliedNow(
        (9 * MS, 0.2), False, False
    )
    # none for the stall time (the plant's torque_timeout): the rod is unpowered
    last = 12 * MS + STALL_NS + 1
    assert applied_realtime(applied, last, 0, STALL_NS) == AppliedNow((last, 0.0), True, False)
    assert not applied_realtime(applied, last - 1, 0, STALL_NS).unpowered


@pytest.mark.parametrize(
    'last_ns, first_ns, expected',
    [
        (50 * MS, 0, AppliedNow(None, False, True)),  # none yet, not for long
        (101 * MS, 0, AppliedNow((101 * MS, 0.0), True, True)),  # none since our first
        (101 * MS, None, AppliedNow(None, False, True)),  # (no first sample yet)
    ],
)
def test_realtime_with_no_applied_torque_at_all(last_ns, first_ns, expected):
    """A motor not yet discovered delivers nothing either (Fast DDS matching late)."""
    assert applied_realtime({}, last_ns, first_ns, STALL_NS) == expected
