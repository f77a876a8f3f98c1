"""Bumpless transfer's bookkeeping without ROS: who drove the plant at a controller's last
sample, and when the forwarded command of that sample is awaited (golden values: what
controller_node did)."""

import pytest

from aeropend_control.bumpless import STALE_SAMPLES, Driver, forwarded_lockstep, who_drove
from aeropend_control.sampling import NEVER, ON_ITS_WAY, Awaited

MS = 1_000_000


def test_a_forwarded_command_not_ours_means_another_controller_drove():
    commanded = {4 * MS: 0.25}
    assert who_drove((4 * MS, 0.25), commanded, swappable=True) is Driver.US
    # the selector forwards floats exactly: any difference is another controller's
    assert who_drove((4 * MS, 0.25 + 1e-16), commanded, swappable=True) is Driver.OTHER
    # a stamp we did not answer (under load each controller drops late samples)
    assert who_drove((3 * MS, 0.25), commanded, swappable=True) is Driver.OTHER


@pytest.mark.parametrize(
    'swappable, unpowered, driver',
    [
        (False, False, Driver.US),  # no selector: we drive the motor
        (False, True, Driver.US),
        (True, False, Driver.UNKNOWN),  # behind a selector, nothing forwarded
        (True, True, Driver.NOBODY),  # ... and no torque reaches the rod at all
    ],
)
def test_with_nothing_forwarded(swappable, unpowered, driver):
    assert who_drove(None, {}, swappable=swappable, unpowered=unpowered) is driver


def test_only_our_own_or_nobodys_windup_is_conditioned():
    assert {d for d in Driver if d.windup_is_ours} == {Driver.US, Driver.NOBODY}


def test_the_forwarded_command_of_our_last_sample_is_awaited_while_it_can_come():
    last = 10 * MS
    assert forwarded_lockstep({last: 0.5}, last, 12 * MS, 2, MS) == Awaited.came(0.5)
    # a couple of encoder samples ahead: only reordering, wait for it
    assert forwarded_lockstep({9 * MS: 0.1}, last, 12 * MS, 2, MS) is ON_ITS_WAY
    # a later one came (one writer, in order): ours never will
    assert forwarded_lockstep({11 * MS: 0.1}, last, 12 * MS, 2, MS) is NEVER
    # (a stamp beyond our newest encoder sample may be an old timeline's: no proof)
    assert forwarded_lockstep({13 * MS: 0.1}, last, 12 * MS, 2, MS) is ON_ITS_WAY


def test_the_forwarded_command_is_given_up_far_behind():
    last = 10 * MS
    ahead = last + STALE_SAMPLES * MS
    assert forwarded_lockstep({}, last, ahead, 1, MS) is ON_ITS_WAY
    assert forwarded_lockstep({}, last, ahead + 1, 1, MS) is NEVER  # the plant far ahead
    assert forwarded_lockstep({}, last, last, STALE_SAMPLES, MS) is ON_ITS_WAY
    assert forwarded_lockstep({}, last, last, STALE_SAMPLES + 1, MS) is NEVER
