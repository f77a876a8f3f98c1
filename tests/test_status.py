"""What a node says about its state (``aeropend_msgs_util.runtime.status.StateLog``): each change
logged at once, a flapping state summed up (issue 26: the plant logged unpowered/running
1 213 times in eight minutes, the motor's watchdog tripped/cleared as often), and the
state itself always exact. ROS-free: a fake logger and a fake clock."""

from __future__ import annotations

import re

import pytest

from aeropend_msgs_util.runtime.status import StateLog

RUNNING, UNPOWERED = 'running', 'unpowered: no applied torque'


class FakeLogger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, text: str) -> None:
        self.lines.append(('info', text))

    def warning(self, text: str) -> None:
        self.lines.append(('warn', text))


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def log():
    logger, clock = FakeLogger(), FakeClock()
    state = StateLog(
        logger, 'waiting to start', warn_states=(UNPOWERED,), window_s=10.0, burst=4, clock=clock
    )
    return state, logger, clock


def test_each_change_is_logged_at_once_with_its_severity(log):
    state, logger, clock = log
    assert state.set(UNPOWERED, 'none yet')
    assert logger.lines == [('warn', 'unpowered: no applied torque: none yet')]
    assert not state.set(UNPOWERED, 'none yet')  # no change, nothing said
    clock.t += 0.2
    assert state.set(RUNNING, 'applied torque from t = 0.2 s')
    assert logger.lines[-1] == ('info', 'running: applied torque from t = 0.2 s')
    assert len(logger.lines) == 2 and state.state == RUNNING


def flap(state, clock, n: int, every: float) -> list[str]:
    """n changes between running and unpowered, one every ``every`` seconds on average,
    70 % of the time unpowered; returns the state after each change."""
    seen = []
    for i in range(n):
        going_down = state.state == RUNNING
        clock.t += every * (0.6 if going_down else 1.4)  # time in the state left
        state.set(UNPOWERED if going_down else RUNNING, f'change {i}')
        seen.append(state.state)
    return seen


def test_a_flapping_state_is_summed_up_once_per_window(log):
    state, logger, clock = log
    state.set(RUNNING, 'starting')
    start = clock.t
    seen = flap(state, clock, 400, every=0.05)  # 20 s of flapping, 20 changes a second
    # the state is exact at every change, whatever the log says
    assert seen == [UNPOWERED, RUNNING] * 200 and state.state == RUNNING
    assert state.changes == 401
    # the first four changes within 10 s logged, the fifth with a note, then one line per
    # window: 401 changes in 20 s make 5 + 1 lines, not 401
    assert len(logger.lines) == 6, logger.lines
    assert [t for _, t in logger.lines[:4]] == [
        'running: starting',
        'unpowered: no applied torque: change 0',
        'running: change 1',
        'unpowered: no applied torque: change 2',
    ]
    assert logger.lines[4][1].startswith(
        'running: change 3 (5 changes within 10 s: further changes are summed up every 10 s)'
    )
    level, summary = logger.lines[5]
    assert level == 'warn'  # it was unpowered part of the time
    m = re.fullmatch(
        r'(\d+) state changes in the last ([0-9.]+) s \(running ([0-9.]+) s, '
        r'unpowered: no applied torque ([0-9.]+) s\); now (.*)',
        summary,
    )
    assert m, summary
    changes, window, running, unpowered = (float(x) for x in m.groups()[:4])
    assert window == pytest.approx(10.0, abs=0.1)
    assert unpowered / window == pytest.approx(0.7, abs=0.02)
    assert running + unpowered == pytest.approx(window, abs=0.1)  # (printed to 0.1 s)
    assert changes == pytest.approx(window / 0.05, abs=2)
    assert m.group(5).startswith(('running: change', 'unpowered: no applied torque: change'))
    # the second window closes on flush (a node's one-second timer), with no change coming
    clock.t = start + 26.0
    state.flush()
    assert len(logger.lines) == 7
    assert logger.lines[6][1].endswith('now running: change 399')
    # a window without changes ends the summing up: the next change is logged at once
    clock.t += 10.5
    state.flush()
    assert len(logger.lines) == 7
    clock.t += 0.1
    state.set(UNPOWERED, 'none since t = 36 s')
    assert logger.lines[-1] == ('warn', 'unpowered: no applied torque: none since t = 36 s')


def test_flush_before_the_window_is_over_says_nothing(log):
    state, logger, clock = log
    state.set(RUNNING)
    flap(state, clock, 10, every=0.1)
    lines = len(logger.lines)
    clock.t += 1.0
    state.flush()
    assert len(logger.lines) == lines
    assert state.state == RUNNING


def test_changes_spread_out_are_each_logged(log):
    """A trip a minute (a real fault now and then) is never summed up."""
    state, logger, clock = log
    for i in range(20):
        clock.t += 60.0
        state.set(UNPOWERED if i % 2 == 0 else RUNNING, f'change {i}')
        state.flush()
    assert len(logger.lines) == 20
    assert all('summed up' not in t for _, t in logger.lines)


def test_state_log_refuses_a_window_that_cannot_be():
    with pytest.raises(ValueError):
        StateLog(FakeLogger(), 'x', window_s=0.0)
    with pytest.raises(ValueError):
        StateLog(FakeLogger(), 'x', burst=0)
    with pytest.raises(ValueError):
        StateLog(FakeLogger(), 'x', quiet_s=0.0)


def test_a_change_after_a_quiet_spell_is_logged_at_once(log):
    """A start-up that flapped must not hide the trip that comes seconds later (a node
    killed mid-run): after ``quiet_s`` without a change, the next one is news."""
    state, logger, clock = log
    state.set(RUNNING)
    flap(state, clock, 8, every=0.05)  # start-up: summing up from the 4th on
    assert len(logger.lines) == 5 and state.state == RUNNING
    clock.t += 6.0  # quiet, within the summing-up window
    state.set(UNPOWERED, 'none since t = 9 s')
    # the held changes summed up first, then the news, at once
    assert logger.lines[-2][1].startswith('4 state changes in the last 6.') and logger.lines[-2][
        1
    ].endswith('now running: change 7')
    assert logger.lines[-1] == ('warn', 'unpowered: no applied torque: none since t = 9 s')
    clock.t += 1.0
    state.set(RUNNING, 'applied torque again at t = 10 s')
    assert logger.lines[-1] == ('info', 'running: applied torque again at t = 10 s')
