"""Stream admission (ROS-free): one writer, stamps in line, jumps only when confirmed."""

import pytest

from aeropend_msgs_util.cdr import encode_joint_state
from aeropend_msgs_util.plausible import SpeedCheck, clock_sample, pivot_sample
from aeropend_msgs_util.streams import (
    ACCEPT,
    DUPLICATE,
    GAP,
    HELD,
    NEW_TIMELINE,
    RETRACT,
    StampTimeline,
    WriterTracker,
)

MS = 1_000_000


def _running(start_ms=5000, n=10, **kw):
    """A timeline that has seen ``n`` samples at 1 kHz (tolerance 20 ms)."""
    tl = StampTimeline(**kw)
    for k in range(start_ms, start_ms + n):
        tl.admit(k * MS)
    return tl


def test_in_line_stamps_lost_samples_and_duplicates():
    tl = StampTimeline()
    verdicts = [tl.admit(s).verdict for s in (0, MS, 2 * MS, 2 * MS, 12 * MS, 13 * MS)]
    assert verdicts == [ACCEPT, ACCEPT, ACCEPT, DUPLICATE, ACCEPT, ACCEPT]  # 9 lost: in line
    assert tl.period == MS and tl.tolerance == 20 * MS


def test_tolerance_follows_the_stream_rate():
    slow = StampTimeline()
    for k in range(5):  # a 1 Hz plant: every step is 1 s
        assert slow.admit(k * 1000 * MS).verdict == ACCEPT
    assert slow.tolerance == 20_000 * MS


@pytest.mark.parametrize('bad_ms', [0, 4000, 5000 + 200, 9_000_000])
def test_one_stamp_back_or_far_ahead_is_held_then_refused(bad_ms):
    # (0 and 1 s in the past; 0.2 s and hours ahead)
    tl = _running()
    assert tl.admit(bad_ms * MS, 'bad', clock_ns=5009 * MS).verdict == HELD
    a = tl.admit(5010 * MS)
    assert a.verdict == ACCEPT and a.refused == 1 and not a.released
    assert tl.last == 5010 * MS


def test_a_jump_back_corroborated_by_the_clock_is_a_new_timeline_at_once():
    tl = _running()
    a = tl.admit(0, 'first', clock_ns=0)
    assert a.verdict == NEW_TIMELINE and a.released == [(0, 'first')]
    assert tl.admit(MS).verdict == ACCEPT


def test_a_jump_is_confirmed_later_by_the_clock_or_by_samples():
    tl = _running()
    assert tl.admit(0, 'a', clock_ns=5009 * MS).verdict == HELD
    assert tl.recheck(4990 * MS) is None  # the clock has not gone back
    a = tl.recheck(0)  # now it has (a restarted plant)
    assert a.verdict == NEW_TIMELINE and a.released == [(0, 'a')]

    tl = _running()
    assert [tl.admit(k * MS, k).verdict for k in range(3)] == [HELD, HELD, NEW_TIMELINE]
    assert tl.last == 2 * MS and tl.period == MS


def test_a_confirmed_jump_ahead_is_a_gap_not_a_new_timeline():
    # a realtime plant that skipped 0.5 s after a stall: its clock skipped too
    tl = _running()
    a = tl.admit(5509 * MS, 'x', clock_ns=5509 * MS)
    assert a.verdict == GAP and a.released == [(5509 * MS, 'x')]
    assert tl.admit(5510 * MS).verdict == ACCEPT and tl.period == MS  # the rate is back


def test_a_restart_at_a_lower_rate_is_followed():
    # a 1 kHz plant restarted at 10 Hz: confirmed by three samples at the new spacing ...
    tl = _running()
    assert [tl.admit(k * 100 * MS).verdict for k in range(3)] == [HELD, HELD, NEW_TIMELINE]
    assert tl.admit(300 * MS).verdict == ACCEPT
    # ... or by the clock, one sample at a time until the new spacing is in line again
    tl = _running()
    assert tl.admit(0, clock_ns=[0]).verdict == NEW_TIMELINE
    assert tl.admit(100 * MS, clock_ns=[100 * MS]).verdict == GAP
    assert tl.admit(200 * MS).verdict == ACCEPT


def test_a_silent_peer_does_not_veto_a_jump_another_corroborates():
    tl = _running()
    # two peers: one stuck on the old timeline (a dead controller), one that jumped too
    assert tl.admit(0, clock_ns=[5009 * MS, 0]).verdict == NEW_TIMELINE


def test_a_peer_with_no_sample_yet_corroborates_nothing():
    # (issue 26: a jump on a torque input before any encoder sample raised a TypeError)
    tl = StampTimeline()
    for stamp in (5000 * MS, 6000 * MS):
        assert tl.admit(stamp, clock_ns=lambda: [None]).verdict == ACCEPT
    assert tl.admit(1000 * MS, clock_ns=lambda: [None]).verdict == HELD
    assert tl.admit(1001 * MS, clock_ns=[None, 1001 * MS]).verdict == NEW_TIMELINE


def test_inconsistent_candidates_do_not_add_up_to_a_jump():
    tl = _running()
    assert tl.admit(0).verdict == HELD
    a = tl.admit(90_000 * MS)  # neither the timeline nor the held one
    assert a.verdict == HELD and a.refused == 1
    assert tl.admit(0).verdict == HELD  # behind the held one: refuses it again
    assert len(tl.held) == 1


def test_writer_tracker_follows_one_writer_counts_gaps_and_hands_over_after_silence():
    w = WriterTracker(window=1000, handover_s=0.1)
    assert all(w.admit(s, 0.001 * s) for s in range(1, 50))
    assert w.admit(53, 0.05)  # 50..52 lost
    assert w.lost == 3
    # a second writer, numbered from 1, while the first is alive: refused
    assert not w.admit(1, 0.051, writer_count=lambda: 2)
    assert not w.admit(2, 0.052, writer_count=lambda: 2)
    assert w.admit(54, 0.053)
    # the followed writer dies (SIGKILL: still in the graph for a while); a restarted one
    # takes over after the hand-over time, once three consecutive samples confirm it,
    # with no loss counted for the new numbering
    assert not w.admit(1, 0.1, writer_count=lambda: 2)
    assert not w.admit(2, 0.2, writer_count=lambda: 2)
    assert not w.admit(3, 0.201, writer_count=lambda: 2)
    assert w.admit(4, 0.202, writer_count=lambda: 2)
    assert w.changes == 1 and w.lost == 3
    assert w.admit(5, 0.203) and w.admit(None, 0.204)  # no numbers: no judgement


def test_with_two_writers_only_the_very_next_number_is_the_followed_writers():
    w = WriterTracker(window=1000, handover_s=0.1)
    assert all(w.admit(s, 0.001 * s) for s in range(1, 20))
    # another writer numbering 50 ahead, both alive: its samples are refused
    two = lambda: 2  # noqa: E731
    assert not w.admit(70, 0.020, two) and not w.admit(71, 0.021, two)
    assert w.admit(20, 0.022, two) and w.lost == 0


def test_pivot_sample_reads_the_pivot_and_names_the_reason():
    def sample(names, field='position', **arrays):
        return pivot_sample(encode_joint_state(1, 500, name=names, **arrays), field, 10.0)

    assert sample(['pivot'], position=[0.5]) == (1_000_000_500, 0.5, None)
    assert sample(['left', 'pivot'], position=[9.0, 0.5])[1] == 0.5
    assert sample(['pivot'], 'effort', effort=[-2.0])[1] == -2.0
    for names, arrays, why in (
        (['wrist'], {'position': [0.5]}, "no joint 'pivot'"),
        (['pivot'], {}, 'no position'),
        (['pivot'], {'position': [float('nan')]}, 'is nan'),
        (['pivot'], {'position': [1e300]}, 'beyond'),
    ):
        stamp, value, reason = sample(names, **arrays)
        assert value is None and why in reason
    assert 'not a JointState' in pivot_sample(b'\x00\x01\x00\x00xx', 'position', 1.0)[2]
    assert 'not a Clock' in clock_sample(b'\x00\x01')[2]


def test_speed_check_refuses_a_jump_and_heals_with_time():
    check = SpeedCheck(max_speed=100.0)

    def take(stamp, angle):
        why = check.reason(stamp, angle)
        if why is None:
            check.accept(stamp, angle)
        return why

    assert take(0, 0.10) is None
    assert take(1 * MS, 0.15) is None  # 50 rad/s
    assert 'rad/s' in take(2 * MS, 3.0)  # 2850 rad/s: a glitch, not taken
    assert take(3 * MS, 0.16) is None  # the real rod, next sample
    assert take(40 * MS, 3.0) is None  # 76 rad/s over 37 ms: possible
    with pytest.raises(ValueError):
        StampTimeline(min_tolerance_ns=0)


def test_a_lone_early_sample_is_retracted_when_the_stream_comes_behind_it():
    # (issue 25: stamped 1 ns ahead of the next real sample, it made that one a jump back
    # the reference's clock corroborated, and the controller started over)
    tl = StampTimeline()
    for k in range(5):
        assert tl.admit(k * MS).verdict == ACCEPT
    assert tl.admit(5 * MS + 1).verdict == ACCEPT  # nothing can tell it yet
    back = tl.admit(5 * MS, 'real', clock_ns=5 * MS)
    assert (back.verdict, back.released, back.retracted) == (
        RETRACT,
        [(5 * MS, 'real')],
        5 * MS + 1,
    )
    assert [tl.admit(k * MS).verdict for k in (6, 7)] == [ACCEPT, ACCEPT]
    assert tl.period == MS


def test_a_sample_a_hair_behind_the_newest_is_no_timeline_a_clock_confirms():
    tl = StampTimeline()
    for k in range(5):
        tl.admit(k * MS)
    assert tl.admit(4 * MS - 1, clock_ns=4 * MS).verdict == HELD  # the clock is near it
    after = tl.admit(5 * MS, clock_ns=5 * MS)
    assert (after.verdict, after.refused) == (ACCEPT, 1)


def test_a_stranger_does_not_take_over_from_a_slow_writer_that_paused():
    # (issue 25: a slow lockstep run's writer, 20 samples a second, paused 0.15 s; a
    # stranger with in-line stamps took over at once and reset hinf)
    w, two = WriterTracker(handover_s=0.1), lambda: 2
    assert all(w.admit(s, 0.05 * s) for s in range(1, 40))
    t = 39 * 0.05 + 0.15
    assert not any(w.admit(100 + k, t + 0.001 * k, two) for k in range(5))
    assert w.admit(40, t + 0.01, two) and w.changes == 0  # the real writer goes on
    # silent for ten of its gaps, the newcomer is taken on its third sample in a row
    t += 0.8
    assert [w.admit(200 + k, t + 0.001 * k, two) for k in range(3)] == [False, False, True]
    assert w.changes == 1


def _restarted_beside_its_dead_writer(writers=lambda: 2):
    """A 1 kHz writer followed to number 3649, SIGKILLed, and a new one taken on.

    The shape of a real by-hand restart (issue 25; the reference's /clock, load 10): the
    dead writer stays in the graph (``writers() == 2``), the new one's first sample to
    reach the reader is its number 407, 3 s after the old one's last; it is taken on its
    third (at once when the dead one has left the graph: a SIGINTed writer). Returns the
    tracker and the new writer's publication time of a number.
    """
    w = WriterTracker()
    for s in range(1, 3650):  # (one writer in the graph, as before the kill)
        assert w.admit(s, 0.001 * s, sent_s=0.001 * s)
    sent = lambda s: 6.0 + 0.001 * s  # noqa: E731  (the new writer, from 6.0 s)
    taken = [w.admit(s, sent(s) + 0.0005, writers, sent(s)) for s in (407, 408, 409)]
    assert taken == ([False, False, True] if writers() > 1 else [True] * 3)
    assert w.changes == 1
    assert all(w.admit(s, sent(s) + 0.0005, writers, sent(s)) for s in range(410, 2153))
    return w, sent


@pytest.mark.parametrize('writers', [2, 1], ids=['SIGKILL: dead writer in graph', 'SIGINT'])
def test_a_dead_writer_in_the_graph_leaves_the_next_writers_losses_losses(writers):
    # (issue 25: after a SIGKILLed plant's restart a reader held up 0.3 s got the new
    # plant's number 2153 0.3 s late and 2357 3 ms after it, 2154..2356 lost on the way;
    # with the dead writer still counted the reference and the motor refused the next
    # 412-420 ticks as a "second writer", the losses uncounted; after a SIGINTed plant's
    # restart the same stall counted 203 lost)
    w, sent = _restarted_beside_its_dead_writer(lambda: writers)
    held_up = sent(2153) + 0.3
    assert w.admit(2153, held_up, lambda: writers, sent(2153))
    after = [
        w.admit(s, held_up + 0.003 + 0.0001 * k, lambda: writers, sent(s))
        for k, s in enumerate(range(2357, 2400))
    ]
    assert all(after) and w.lost == 203 and w.changes == 1


def test_beside_a_dead_writer_a_stranger_still_does_not_take_over():
    w, sent = _restarted_beside_its_dead_writer(lambda: 3)
    # a stranger numbered just ahead of the followed writer, published right after its
    # sample (a gap its rate cannot explain): refused, the followed writer goes on
    assert not w.admit(2160, sent(2152) + 0.0007, lambda: 3, sent(2152) + 0.0002)
    assert w.admit(2153, sent(2153) + 0.0005, lambda: 3, sent(2153))
    # once a stranger has been heard, a gap is taken for it until it has been silent
    # for the hand-over time: its next sample is refused, even numbered in line
    assert not w.admit(2155, sent(2154) + 0.0005, lambda: 3, sent(2154))
    assert w.admit(2154, sent(2154) + 0.0006, lambda: 3, sent(2154))
    assert w.lost == 0 and w.changes == 1
    # silent for longer than that, it is gone as far as the stream can tell: a loss of
    # the followed writer is a loss again
    later = sent(2400)
    assert w.admit(2400, later + 0.0005, lambda: 3, later) and w.lost == 245
