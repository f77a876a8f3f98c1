"""The controller's sampling without ROS: lockstep pairing by stamp, realtime sample and
hold, the zero-order hold's grid at rate_hz (golden values: what controller_node did)."""

import random

import pytest

from aeropend_control.sampling import (
    NEVER,
    ON_ITS_WAY,
    Arrival,
    Awaited,
    References,
    SampleGrid,
    forget_before,
    newest_at_or_before,
)

MS = 1_000_000


def _refs(*pairs, capacity=1000) -> References:
    refs = References(capacity)
    for ns, r in pairs:
        refs.add(ns, r)
    return refs


def test_lockstep_pairs_by_stamp_and_waits_for_a_reference_not_yet_in():
    refs = _refs((0, 0.0), (1 * MS, 0.5))
    assert refs.paired(0, MS) == 0.0 and refs.paired(1 * MS, MS) == 0.5
    assert refs.paired(2 * MS, MS) is None  # not arrived yet: wait
    refs.add(2 * MS, 0.75)
    assert refs.paired(2 * MS, MS) == 0.75


def test_lockstep_stands_in_for_a_lost_reference():
    # the one of 2 ms was lost: a later one came, so the newest before it stands in
    refs = _refs((0, 0.1), (1 * MS, 0.2), (3 * MS, 0.4))
    assert refs.paired(2 * MS, MS) == 0.2
    # the very first was lost: the next one, if within a controller period
    refs = _refs((1 * MS, 0.2), (2 * MS, 0.3))
    assert refs.paired(0, MS) == 0.2
    assert refs.paired(0, MS // 2) is None  # (a period of 0.5 ms: too far)


def test_realtime_holds_the_newest_reference_at_or_before_the_sample():
    refs = References()
    assert refs.held(5 * MS) is None  # before the first one
    refs.add(2 * MS, 0.2)
    refs.add(4 * MS, 0.4)
    assert refs.held(3 * MS) == 0.2
    assert refs.held(4 * MS) == 0.4 and refs.held(100 * MS) == 0.4  # held
    assert refs.held(1 * MS) == 0.2  # all came later: the oldest kept


def test_references_are_bounded_and_ordered_whatever_the_arrival_order():
    refs = _refs((3, 0.3), (1, 0.1), (2, 0.2), (1, 0.15), capacity=2)
    assert len(refs) == 2 and (refs.oldest, refs.newest) == (2, 3)
    assert 1 not in refs and refs.paired(2, 1) == 0.2


def test_pruning_keeps_the_newest_at_or_before_a_sample():
    refs = _refs(*((k * MS, k / 10) for k in range(6)))
    refs.keep_from(3 * MS)
    assert (refs.oldest, len(refs)) == (3 * MS, 3)
    refs.keep_from(int(3.5 * MS))  # (3 ms is still the newest at or before)
    assert refs.oldest == 3 * MS
    refs.keep_from(0)  # none before: nothing goes
    assert len(refs) == 3


def test_a_jump_back_in_time_drops_the_old_timelines_references():
    refs = _refs(*((k * MS, k / 10) for k in range(6)))
    refs.drop_after(2 * MS)
    assert (refs.oldest, refs.newest) == (0, 2 * MS) and 3 * MS not in refs
    refs.clear()
    assert len(refs) == 0 and refs.oldest is None and refs.newest is None


def test_the_grid_computes_at_rate_hz_and_holds_in_between():
    """A 1 kHz plant under a 250 Hz controller: every fourth sample is computed on."""
    grid = SampleGrid(4 * MS)
    computed = []
    for k in range(10):
        if grid.due(k * MS):
            computed.append(k)
            grid.computed(k * MS)
    assert computed == [0, 4, 8]
    # off the grid (a sample stamped 5.5 ms): the next instant is the grid's next, 8 ms
    grid = SampleGrid(4 * MS)
    grid.computed(int(5.5 * MS))
    assert grid.next_ns == 8 * MS and not grid.due(7 * MS) and grid.due(8 * MS)
    grid.reset()
    assert grid.due(0)


def test_the_newest_at_or_before_walks_a_store_filled_in_order():
    store = {1: 0.1, 3: 0.3, 5: 0.5}
    assert newest_at_or_before(store, 4) == (3, 0.3)
    assert newest_at_or_before(store, 5) == (5, 0.5)
    assert newest_at_or_before(store, 0) is None and newest_at_or_before({}, 9) is None


def test_forget_before_prunes_every_store_from_its_oldest():
    a, b = {1: 0.1, 2: 0.2, 3: 0.3}, {2: 0.0, 5: 0.5}
    forget_before((a, b), 3)
    assert a == {3: 0.3} and b == {5: 0.5}


def test_an_awaited_input_is_in_on_its_way_or_never():
    assert Awaited.came(0.25).sample(7) == (7, 0.25)
    assert Awaited.came(0.0).sample(7) == (7, 0.0)  # (the rod got none: a value)
    assert ON_ITS_WAY.sample(7) is None and ON_ITS_WAY.arrival is Arrival.ON_ITS_WAY
    assert NEVER.sample(7) is None and NEVER.arrival is Arrival.NEVER


@pytest.mark.parametrize('dt_ns', [MS, 4 * MS])
def test_lockstep_pairing_never_depends_on_the_arrival_order(dt_ns):
    """The lockstep promise: the same references in any order pair the same."""
    pairs = [(k * MS, k / 7) for k in range(20)]
    expected = [_refs(*pairs).paired(k * MS, dt_ns) for k in range(20)]
    rng = random.Random(1)
    for _ in range(20):
        rng.shuffle(pairs)
        assert [_refs(*pairs).paired(k * MS, dt_ns) for k in range(20)] == expected
