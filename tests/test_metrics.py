"""Tests for aeropend_control.metrics."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from aeropend_control.metrics import SSE_FRACTION, profile_metrics, sample_gaps, step_metrics

# --- analytic responses ----------------------------------------------------------


def second_order_step(t, zeta, wn, t_step=0.0, y0=0.0, r=1.0):
    """Unit-gain 2nd-order step response from y0 to r at t_step (0 < zeta < 1)."""
    s = np.clip(np.asarray(t, float) - t_step, 0.0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    g = 1.0 - np.exp(-zeta * wn * s) / math.sqrt(1 - zeta**2) * np.sin(wd * s + phi)
    return y0 + (r - y0) * g


def first_order_step(t, tau, t_step=0.0, y0=0.0, r=1.0):
    s = np.clip(np.asarray(t, float) - t_step, 0.0, None)
    return y0 + (r - y0) * (1.0 - np.exp(-s / tau))


def dense_settling_time(f, r_final, tol, t_a, t_b, n=400001):
    """Last time |f - r_final| = tol on [t_a, t_b]: dense grid, then brentq on the
    last exit from the band."""
    tt = np.linspace(t_a, t_b, n)
    out = np.abs(f(tt) - r_final) > tol
    i = np.flatnonzero(out)[-1]
    g = lambda s: abs(f(np.array([s]))[0] - r_final) - tol  # noqa: E731
    return brentq(g, tt[i], tt[i + 1], xtol=1e-13)


def dense_crossing(f, level, t_a, t_b, n=400001):
    tt = np.linspace(t_a, t_b, n)
    i = np.flatnonzero(f(tt) >= level)[0]
    return brentq(lambda s: f(np.array([s]))[0] - level, tt[i - 1], tt[i], xtol=1e-13)


# --- second order ---------------------------------------------------------------


@pytest.mark.parametrize('zeta, wn', [(0.5, 5.0), (0.63, 2.0), (0.2, 8.0)])
def test_second_order_step(zeta, wn):
    t_step, T = 1.0, 1.0 + 12.0 / (zeta * wn)
    t = np.arange(0.0, T, 1e-3)
    f = lambda tt: second_order_step(tt, zeta, wn, t_step=t_step)  # noqa: E731
    y = f(t)
    m = step_metrics(t, y, 1.0, t_step=t_step)

    # exact peak and overshoot
    wd = wn * math.sqrt(1 - zeta**2)
    mp = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m['step'] == pytest.approx(1.0)
    assert m['direction'] == 1
    assert m['overshoot_percent'] == pytest.approx(100 * mp, abs=2e-3)
    assert m['peak'] == pytest.approx(1 + mp, abs=2e-5)
    assert m['peak_time'] == pytest.approx(t_step + math.pi / wd, abs=1e-3)

    # rise time against dense root finding (no closed form for 10-90 %)
    t10 = dense_crossing(f, 0.1, t_step, T)
    t90 = dense_crossing(f, 0.9, t_step, T)
    assert m['t10'] == pytest.approx(t10, abs=1e-5)
    assert m['t90'] == pytest.approx(t90, abs=1e-5)
    assert m['rise_time'] == pytest.approx(t90 - t10, abs=2e-5)

    # 2 % settling time: dense numerical value...
    ts_dense = dense_settling_time(f, 1.0, 0.02, t_step, T)
    assert m['settled'] is True
    assert m['settling_time_abs'] == pytest.approx(ts_dense, abs=1e-4)
    assert m['settling_time'] == pytest.approx(ts_dense - t_step, abs=1e-4)
    # ...and the envelope bound: |e| <= e^{-zeta wn t}/sqrt(1-zeta^2), so it settles
    # no later than t_env. The envelope is reached at some extremum of the sine in
    # the half period before t_env, so it settles no earlier than t_env - pi/wd.
    t_env = -math.log(0.02 * math.sqrt(1 - zeta**2)) / (zeta * wn)
    assert t_env - math.pi / wd - 1e-9 <= m['settling_time'] <= t_env + 1e-9
    # the "4/(zeta wn)" rule of thumb lies within the same half-period bracket
    assert abs(m['settling_time'] - 4 / (zeta * wn)) < math.pi / wd

    # settled long before the end: tail error ~ 0
    assert abs(m['steady_state_error']) < 1e-5
    assert m['sse_window'] == pytest.approx(SSE_FRACTION * (t[-1] - t_step), abs=2e-3)
    assert m['peak_u'] is None and m['peak_volts'] is None


def test_paper_fig9_like_step():
    # A 7.78 % overshoot step to pi rad at t = 1 s (as in Sec. 4, Fig. 9) gives peak 3.386.
    zeta = 0.63
    t = np.arange(0.0, 15.0, 1e-3)
    y = second_order_step(t, zeta, 1.4, t_step=1.0, r=math.pi)
    m = step_metrics(t, y, math.pi, t_step=1.0)
    mp = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m['overshoot_percent'] == pytest.approx(100 * mp, abs=1e-3)
    assert m['peak'] == pytest.approx(math.pi * (1 + mp), abs=1e-4)
    assert m['peak'] == pytest.approx(3.386, abs=2e-3)


def test_downward_step_and_band():
    zeta, wn = 0.4, 3.0
    t = np.arange(0.0, 15.0, 1e-3)
    f = lambda tt: second_order_step(tt, zeta, wn, t_step=0.5, y0=2.0, r=-1.0)  # noqa: E731
    y = f(t)
    m = step_metrics(t, y, -1.0, t_step=0.5, band=0.05)
    mp = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m['direction'] == -1
    assert m['step'] == pytest.approx(-3.0)
    assert m['y_initial'] == pytest.approx(2.0)
    assert m['peak'] == pytest.approx(-1.0 - 3.0 * mp, abs=1e-4)  # min, not max
    assert m['overshoot_percent'] == pytest.approx(100 * mp, abs=2e-3)
    ts = dense_settling_time(f, -1.0, 0.05 * 3.0, 0.5, 15.0)
    assert m['settling_time_abs'] == pytest.approx(ts, abs=1e-4)
    # a wider band settles earlier than the 2 % band
    m2 = step_metrics(t, y, -1.0, t_step=0.5)
    assert m2['settling_time'] > m['settling_time']


# --- first order ----------------------------------------------------------------


def test_first_order_step():
    tau, t_step = 0.4, 2.0
    t = np.linspace(0.0, 10.0, 10001)
    y = first_order_step(t, tau, t_step=t_step, y0=0.5, r=1.5)
    m = step_metrics(t, y, 1.5, t_step=t_step)
    assert m['overshoot_percent'] == 0.0
    assert m['peak'] <= 1.5
    assert m['rise_time'] == pytest.approx(math.log(9) * tau, abs=1e-5)
    assert m['t10'] == pytest.approx(t_step + math.log(10 / 9) * tau, abs=1e-5)
    assert m['settling_time'] == pytest.approx(math.log(50) * tau, abs=1e-5)  # e^{-t/tau} = 0.02
    # SSE: mean of e^{-s/tau} over the last 5 % of the window [s_a, s_b]
    s_b = 10.0 - t_step
    s_a = s_b - SSE_FRACTION * s_b
    expected = tau * (math.exp(-s_a / tau) - math.exp(-s_b / tau)) / (s_b - s_a)
    assert m['steady_state_error'] == pytest.approx(expected, rel=1e-3, abs=1e-12)


def test_first_order_unsettled_window_and_t_end():
    # 1 s window on tau = 0.5 s: 90 % needs ln(10) tau = 1.15 s, 2 % needs ln(50) tau = 1.96 s.
    tau = 0.5
    t = np.linspace(0.0, 5.0, 5001)
    y = first_order_step(t, tau)
    m = step_metrics(t, y, 1.0, t_step=0.0, t_end=1.0)
    assert m['t_end'] == 1.0
    assert m['t90'] is None and m['rise_time'] is None
    assert m['settled'] is False
    assert m['settling_time'] is None and m['settling_time_abs'] is None
    # mean of e^{-s/tau} over the last 5 % of the window, s in [0.95, 1]
    expected = tau * (math.exp(-0.95 / tau) - math.exp(-1.0 / tau)) / 0.05
    assert m['steady_state_error'] == pytest.approx(expected, rel=1e-4)


def test_step_between_samples_and_explicit_y_initial():
    # t_step = 1.005 is not a sample time (dt = 10 ms), so y is linearly interpolated
    # there. Across the kink of the response that gives y_initial = y(1.01)/2 = 0.00826
    # instead of 0. The 10 %/90 % levels are then measured from that value: p =
    # (y - 0.00826)/(1 - 0.00826). The exact crossings of those levels are
    # 1.005 - tau ln(1 - (0.1 (1 - y0') + y0')) etc., which the test compares with.
    tau = 0.3
    t = np.arange(0.0, 5.0, 0.01)
    y = first_order_step(t, tau, t_step=1.005)
    m = step_metrics(t, y, 1.0, t_step=1.005)
    y0 = float(np.interp(1.005, t, y))
    assert m['y_initial'] == pytest.approx(y0, abs=1e-15)
    assert y0 == pytest.approx(0.5 * (1 - math.exp(-0.005 / tau)), rel=1e-9)
    t10 = 1.005 - tau * math.log(1 - (y0 + 0.1 * (1 - y0)))
    t90 = 1.005 - tau * math.log(1 - (y0 + 0.9 * (1 - y0)))
    # Linear interpolation between samples: the chord sags below the curve by at most
    # dt^2 |y''|/8. Divided by the slope y' that is dt^2/(8 tau) = 4.2e-5 s at any level.
    assert m['t10'] == pytest.approx(t10, abs=6e-5)
    assert m['t90'] == pytest.approx(t90, abs=6e-5)
    assert m['rise_time'] == pytest.approx(math.log(9) * tau, abs=5e-3)
    m2 = step_metrics(t, y, 1.0, t_step=1.005, y_initial=-1.0)  # step of 2
    assert m2['step'] == pytest.approx(2.0)
    assert m2['t10'] < m['t10']


# --- never settles ----------------------------------------------------------------


def test_never_settling_oscillation():
    # undamped: y = 1 - cos(2 pi t), 100 % overshoot, never stays within 2 %
    t = np.linspace(0.0, 10.25, 4101)  # ends where cos(2 pi t) = 0
    y = 1.0 - np.cos(2 * np.pi * t)
    m = step_metrics(t, y, 1.0, t_step=0.0)
    # at t = 10.25, cos = 0, so y = 1 exactly: the final sample is inside the band
    # even though the oscillation never settles. The plain definition reports a
    # settling time; hold > 0 rejects it.
    assert m['overshoot_percent'] == pytest.approx(100.0, abs=1e-6)
    assert m['settled'] is True and m['settling_time'] > 10.2
    mh = step_metrics(t, y, 1.0, t_step=0.0, hold=0.5)
    assert mh['settled'] is False and mh['settling_time'] is None
    # ending at a peak deviation: not settled, no exception
    t2 = np.linspace(0.0, 10.0, 4001)
    m2 = step_metrics(t2, 1.0 - np.cos(2 * np.pi * t2), 1.0, t_step=0.0)
    assert m2['settled'] is False
    assert m2['settling_time'] is None and m2['settling_time_abs'] is None
    # 10 %: cos(2 pi t) = 0.9, 90 %: cos(2 pi t) = 0.1 (first quarter period)
    assert m2['rise_time'] == pytest.approx(
        (math.acos(0.1) - math.acos(0.9)) / (2 * math.pi), abs=1e-5
    )


def test_hold_accepts_a_truly_settled_response():
    t = np.linspace(0.0, 10.0, 10001)
    y = first_order_step(t, 0.4)
    m = step_metrics(t, y, 1.0, t_step=0.0, hold=2.0)
    assert m['settling_time'] == pytest.approx(math.log(50) * 0.4, abs=1e-5)


# --- effort ------------------------------------------------------------------------


def test_peak_u_and_volts_in_window_only():
    t = np.linspace(0.0, 4.0, 401)
    y = first_order_step(t, 0.3, t_step=1.0)
    u = np.where(t < 1.0, -9.0, 2.0 * np.exp(-(t - 1.0)))  # big value before the step
    u[-100] = -3.0
    volts = np.column_stack([np.linspace(0, 5, t.size), -np.linspace(0, 7, t.size)])
    volts[0] = [100.0, 100.0]  # before the step: ignored
    m = step_metrics(t, y, 1.0, t_step=1.0, u=u, volts=volts, t_end=3.5)
    assert m['peak_u'] == pytest.approx(3.0)
    assert isinstance(m['peak_volts'], list) and len(m['peak_volts']) == 2
    assert m['peak_volts'] == pytest.approx([5 * 3.5 / 4, 7 * 3.5 / 4])


# --- staircase profiles --------------------------------------------------------------


def staircase(tau=0.3, dt=1e-3):
    changes = [1.0, 6.0, 11.0, 16.0]
    levels = [0.0, math.pi, math.pi / 2, -math.pi / 4, math.pi / 3]
    t = np.arange(0.0, 21.0, dt)
    r = np.full_like(t, levels[0])
    for tc, lv in zip(changes, levels[1:], strict=True):
        r[t >= tc - 1e-12] = lv
    # exact first-order lag tracking r, piecewise analytic
    y = np.zeros_like(t)
    y_start, seg_start = 0.0, 0.0
    bounds = [0.0] + changes + [np.inf]
    for k in range(len(levels)):
        sel = (t >= bounds[k] - 1e-12) & (t < bounds[k + 1] - 1e-12)
        lv = levels[k]
        s = t[sel] - seg_start
        y[sel] = lv + (y_start - lv) * np.exp(-s / tau)
        if k + 1 < len(bounds) - 1:
            y_start = lv + (y_start - lv) * math.exp(-(bounds[k + 1] - seg_start) / tau)
            seg_start = bounds[k + 1]
    return t, r, y, changes, levels


def test_profile_metrics_staircase():
    tau = 0.3
    t, r, y, changes, levels = staircase(tau)
    u = np.gradient(y, t)
    volts = np.column_stack([np.abs(u), 2 * np.abs(u)])
    steps = profile_metrics(t, y, r, u=u, volts=volts)
    assert len(steps) == 4
    for k, m in enumerate(steps):
        assert m['index'] == k
        assert m['t_step'] == pytest.approx(changes[k], abs=1e-9)
        assert m['r_final'] == pytest.approx(levels[k + 1])
        assert m['r_initial'] == pytest.approx(levels[k])
        expected_end = changes[k + 1] - 1e-3 if k + 1 < len(changes) else t[-1]
        assert m['t_end'] == pytest.approx(expected_end, abs=1e-9)
        assert m['direction'] == (1 if levels[k + 1] > levels[k] else -1)
        # each step is an exact first-order response from the value at the change
        assert m['overshoot_percent'] == 0.0
        assert m['rise_time'] == pytest.approx(math.log(9) * tau, abs=1e-5)
        assert m['settling_time'] == pytest.approx(math.log(50) * tau, abs=1e-5)
        assert abs(m['steady_state_error']) < 1e-6
        assert m['peak_u'] == pytest.approx(abs(levels[k + 1] - m['y_initial']) / tau, rel=5e-3)
        assert m['peak_volts'][1] == pytest.approx(2 * m['peak_volts'][0])


def test_profile_include_initial_and_no_changes():
    t = np.linspace(0.0, 5.0, 5001)
    r = np.full_like(t, 2.0)
    y = first_order_step(t, 0.5, r=2.0)
    assert profile_metrics(t, y, r) == []
    steps = profile_metrics(t, y, r, include_initial=True)
    assert len(steps) == 1
    assert steps[0]['r_initial'] is None
    assert steps[0]['t_step'] == 0.0
    assert steps[0]['rise_time'] == pytest.approx(math.log(9) * 0.5, abs=1e-5)


def test_profile_rejects_non_staircase():
    t = np.linspace(0.0, 1.0, 101)
    with pytest.raises(ValueError, match='piecewise constant'):
        profile_metrics(t, t**2, t)  # a ramp changes every sample
    with pytest.raises(ValueError, match='r contains NaN'):
        profile_metrics(t, t, np.r_[np.zeros(100), np.nan])
    with pytest.raises(ValueError, match='r and t'):
        profile_metrics(t, t, np.zeros(5))


# --- bad inputs ----------------------------------------------------------------------

T_OK = np.linspace(0.0, 2.0, 201)
Y_OK = first_order_step(T_OK, 0.2, t_step=0.5)


@pytest.mark.parametrize(
    'kwargs, match',
    [
        (dict(y=np.r_[Y_OK[:-1], np.nan]), 'y contains NaN'),
        (dict(t=np.r_[T_OK[:-1], np.nan]), 't contains NaN'),
        (dict(u=np.r_[np.zeros(200), np.nan]), 'u contains NaN'),
        (dict(volts=np.r_[np.zeros((200, 2)), [[0.0, np.nan]]]), 'volts contains NaN'),
        (dict(r_final=np.nan), 'r_final is NaN'),
        (dict(t_step=np.nan), 't_step is NaN'),
        (dict(y_initial=np.nan), 'y_initial is NaN'),
        (dict(y=np.r_[Y_OK[:-1], np.inf]), 'y contains inf'),
        (dict(t=np.array([]), y=np.array([])), 't is empty'),
        (dict(y=Y_OK[:-1]), 'different lengths'),
        (dict(u=np.zeros(10)), 'u and t'),
        (dict(volts=np.zeros((201,))), r'volts must be an \(n, k\)'),
        (dict(volts=np.zeros((200, 2))), 'volts and t'),
        (dict(band=0.0), 'band'),
        (dict(band=-0.02), 'band'),
        (dict(band=1.5), 'band'),
        (dict(t=T_OK[::-1].copy()), 'increasing'),
        (dict(t_step=3.0), 't_step'),
        (dict(t_end=0.2), 't_end'),
        (dict(t_end=9.0), 't_end'),
        (dict(r_final=0.0, t_step=0.0), 'zero step'),
        (dict(hold=-1.0), 'hold'),
        (dict(y=np.ones((201, 2))), 'y must be 1-D'),
    ],
)
def test_step_metrics_bad_inputs(kwargs, match):
    args = dict(t=T_OK, y=Y_OK, r_final=1.0, t_step=0.5)
    args.update(kwargs)
    t, y, r_final = args.pop('t'), args.pop('y'), args.pop('r_final')
    with pytest.raises(ValueError, match=match):
        step_metrics(t, y, r_final, **args)


def test_t_step_is_keyword_only():
    with pytest.raises(TypeError):
        step_metrics(T_OK, Y_OK, 1.0, 0.5)


# --- gaps in sampled streams --------------------------------------------------------


def test_sample_gaps_counts_missing_samples_and_the_largest_gap():
    t = np.arange(1000) * 1e-3
    keep = np.ones(1000, bool)
    keep[[100, 101, 102]] = False  # a gap of 4 periods: 3 missing
    keep[500] = False  # 2 periods: 1 missing
    gaps = sample_gaps(t[keep])
    assert gaps.period == pytest.approx(1e-3)
    assert (gaps.gaps, gaps.missing) == (2, 4)
    assert gaps.largest == pytest.approx(4e-3) and gaps.largest_at == pytest.approx(0.103)
    # 1.5 periods is not a gap; 1.6 is one, missing one sample
    assert sample_gaps([0.0, 1.0, 2.0, 3.5]).missing == 0
    assert sample_gaps([0.0, 1.0, 2.0, 3.6]).missing == 1
    # jitter around the period is not a gap, and too few samples say nothing
    jittered = np.arange(100) * 1e-3 + np.random.default_rng(0).uniform(-2e-4, 2e-4, 100)
    assert sample_gaps(jittered).missing == 0
    assert sample_gaps([1.0]).missing == 0 and math.isnan(sample_gaps([]).period)
