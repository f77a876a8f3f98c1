"""Tests for aeropend_plant.identification (Breganon et al. 2021, Sec. 2.2)."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from aeropend_plant.identification import (
    FreeSwingFit,
    Identification,
    fit_free_swing,
    free_response,
    from_peaks,
    simulate_free_swing,
)

# Table 1
T0, Y0 = 0.0, 0.4267
T1, Y1 = 1.1, 0.3691
T2, Y2 = 2.18, 0.3063
PEAKS = (T0, Y0, T1, Y1, T2, Y2)

# eq. 2.5 with the Sec. 2.1 rig values
J_PAPER = (
    (1 / 3) * 0.02 * (2 * 0.1465) ** 2 + 0.295 * 0.306**2 + 0.5 * 0.045 * (0.02**2 + 0.004**2)
)

# Printed values (eqs. 2.13, 2.14 and the b that follows)
A1_PAPER, A2_PAPER, B_PAPER = 0.3045, 33.257, 0.0086


def test_inertia_eq_2_5():
    assert J_PAPER == pytest.approx(0.0282, abs=5e-5)


def test_two_period_reproduces_printed_numbers():
    ident = from_peaks(*PEAKS, J_PAPER, method='two_period')
    assert isinstance(ident, Identification)
    assert ident.method == 'two_period'
    assert ident.a1 == pytest.approx(A1_PAPER, abs=5e-4)
    assert ident.a2 == pytest.approx(A2_PAPER, abs=1e-2)
    assert ident.b == pytest.approx(B_PAPER, abs=5e-5)
    # eq. 2.15 denominator coefficient b/J = 0.305 and the roots alpha +/- j beta
    assert ident.b / J_PAPER == pytest.approx(0.305, abs=1e-3)
    assert ident.alpha == pytest.approx(-ident.a1 / 2)
    assert ident.beta == pytest.approx(2 * math.pi / 1.09, rel=1e-12)
    assert ident.a2 - ident.a1**2 / 4 == pytest.approx(ident.beta**2, rel=1e-12)
    assert 0 < ident.zeta < 0.05
    assert ident.wn == pytest.approx(math.sqrt(ident.a2))


def test_default_method_is_two_period():
    assert from_peaks(*PEAKS, J_PAPER) == from_peaks(*PEAKS, J_PAPER, method='two_period')


def test_as_printed_reading():
    # Eqs. 2.11-2.12 taken literally, worked out by hand:
    #   alpha = ln(0.3691/0.3063)/(1.1 - 2.18) = 0.1865035/(-1.08) = -0.1726876 1/s
    #   a1 = 0.3453752;  beta = 2 pi/1.08 = 5.817764 rad/s
    #   a2 = beta^2 + a1^2/4 = 33.846378 + 0.029821 = 33.87620;  b = a1 J = 0.0097411.
    # So the literal reading is about 13 % off the printed a1 = 0.3045. It is not what
    # the paper computed.
    ident = from_peaks(*PEAKS, J_PAPER, method='as_printed')
    assert ident.method == 'as_printed'
    assert ident.alpha == pytest.approx(-0.1726876, abs=1e-6)
    assert ident.beta == pytest.approx(5.817764, abs=1e-6)
    assert ident.a1 == pytest.approx(0.3453752, abs=1e-6)
    assert ident.a2 == pytest.approx(33.87620, abs=1e-4)
    assert ident.b == pytest.approx(0.0097411, abs=1e-7)
    assert abs(ident.a1 - A1_PAPER) > 0.04


def _true_peaks(a1, a2, theta0, n=3):
    """First n maxima (t >= 0) of the exact free response, refined by 1-D optimisation."""
    t = np.linspace(0.0, 5.0, 50001)
    y = free_response(a1, a2, theta0, 0.0, t)
    idx = [0] + [i for i in range(1, t.size - 1) if y[i] > y[i - 1] and y[i] >= y[i + 1]]
    out = []
    for i in idx[:n]:
        if i == 0:
            out.append((0.0, theta0))
            continue
        res = minimize_scalar(
            lambda s: -free_response(a1, a2, theta0, 0.0, np.array([s]))[0],
            bounds=(t[i - 1], t[i + 1]),
            method='bounded',
            options={'xatol': 1e-12},
        )
        out.append((res.x, -res.fun))
    return out


def test_from_peaks_inverts_exact_response():
    # On an ideal trace, successive maxima are exactly one damped period 2 pi/beta apart.
    # Their ratio is exactly exp(alpha 2 pi/beta), because t = 0 (release at rest) is a
    # maximum too. Both readings then recover (a1, a2). On Table 1 they differ only
    # because the two measured intervals are 1.10 s and 1.08 s.
    a1, a2 = 0.3045, 33.257
    (t0, y0), (t1, y1), (t2, y2) = _true_peaks(a1, a2, 0.4267)
    for method in ('two_period', 'as_printed'):
        ident = from_peaks(t0, y0, t1, y1, t2, y2, J_PAPER, method=method)
        assert ident.a1 == pytest.approx(a1, abs=1e-6)
        assert ident.a2 == pytest.approx(a2, abs=1e-5)


@pytest.mark.parametrize(
    'name, kwargs',
    [
        ('t0', dict(t0=float('nan'))),
        ('y1', dict(y1=float('inf'))),
        ('y0', dict(y0=0.0)),
        ('y2', dict(y2=-0.3)),
        ('J', dict(J=0.0)),
        ('J', dict(J=float('nan'))),
        ('t1', dict(t1=0.0)),
        ('t2', dict(t2=1.0)),
        ('y2', dict(y2=0.5)),  # growing swing
        ('y0', dict(y0='abc')),
    ],
)
def test_from_peaks_validation(name, kwargs):
    args = dict(t0=T0, y0=Y0, t1=T1, y1=Y1, t2=T2, y2=Y2, J=J_PAPER)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        from_peaks(**args)


def test_from_peaks_unknown_method():
    with pytest.raises(ValueError, match='method'):
        from_peaks(*PEAKS, J_PAPER, method='one_period')


def test_identification_is_frozen():
    ident = from_peaks(*PEAKS, J_PAPER)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ident.a1 = 1.0


# --- least-squares fit of eq. 2.7 --------------------------------------------------

T_SWING = np.arange(0.0, 20.0, 0.01)  # 20 s at 100 Hz, like Fig. 3


def test_simulate_free_swing_is_the_ode_solution():
    from scipy.integrate import solve_ivp

    a1, a2, th0 = 0.3045, 33.257, 0.4267
    y = simulate_free_swing(a1, a2, th0, T_SWING)
    sol = solve_ivp(
        lambda _t, x: [x[1], -a1 * x[1] - a2 * x[0]],
        (0, T_SWING[-1]),
        [th0, 0.0],
        t_eval=T_SWING,
        rtol=1e-10,
        atol=1e-12,
    )
    assert np.max(np.abs(y - sol.y[0])) < 1e-7
    # noise is reproducible with a seed
    n1 = simulate_free_swing(a1, a2, th0, T_SWING, noise_std=0.002, seed=3)
    n2 = simulate_free_swing(a1, a2, th0, T_SWING, noise_std=0.002, seed=3)
    assert np.array_equal(n1, n2)
    assert np.std(n1 - y) == pytest.approx(0.002, rel=0.05)


def test_free_response_overdamped_and_critical_match_ode():
    from scipy.integrate import solve_ivp

    tt = np.linspace(0, 5, 201)
    for a1, a2 in ((5.0, 2.0), (4.0, 4.0)):
        y = free_response(a1, a2, 0.3, -0.2, tt)
        sol = solve_ivp(
            lambda _t, x: [x[1], -a1 * x[1] - a2 * x[0]],
            (0, 5),
            [0.3, -0.2],
            t_eval=tt,
            rtol=1e-11,
            atol=1e-13,
        )
        assert np.max(np.abs(y - sol.y[0])) < 1e-8


def test_fit_noise_free_is_exact():
    y = simulate_free_swing(A1_PAPER, A2_PAPER, 0.4267, T_SWING)
    fit = fit_free_swing(T_SWING, y, J=J_PAPER)
    assert isinstance(fit, FreeSwingFit)
    assert fit.success
    assert fit.a1 == pytest.approx(A1_PAPER, abs=1e-8)
    assert fit.a2 == pytest.approx(A2_PAPER, abs=1e-7)
    assert fit.theta0 == pytest.approx(0.4267, abs=1e-9)
    assert fit.omega0 == pytest.approx(0.0, abs=1e-7)
    assert fit.b == pytest.approx(A1_PAPER * J_PAPER, rel=1e-7)
    assert fit.rms < 1e-9
    assert fit.as_dict()['a1'] == fit.a1


# Tolerances for the noisy fit (2 mrad white noise, 2000 samples over 20 s).
# The Cramer-Rao bound for a damped sinusoid A e^{-s t} cos(w t), ignoring the
# amplitude/phase nuisance, is std(w) ~ std(s) ~ sqrt(8 s^3 sigma^2 dt)/A = 7.9e-5 1/s,
# which gives std(a1) = 2 std(s) ~ 1.6e-4 and std(a2) ~ 2 w std(w) ~ 9e-4. The
# nuisance parameters inflate this. A 200-seed Monte Carlo of this fit gave
# std(a1 err) = 2.3e-4 (max 6.4e-4) and std(a2 err) = 1.43e-3 (max 3.9e-3),
# with no measurable bias. That matches the linearised a1_std/a2_std the fit
# reports. Tolerances are about 5 sigma: 1.2e-3 for a1 and 7e-3 for a2.
A1_TOL, A2_TOL = 1.2e-3, 7e-3


@pytest.mark.parametrize('seed', [0, 1, 2, 3, 4])
def test_fit_noisy_trace_recovers_parameters(seed):
    y = simulate_free_swing(A1_PAPER, A2_PAPER, 0.4267, T_SWING, noise_std=0.002, seed=seed)
    fit = fit_free_swing(T_SWING, y, J=J_PAPER)
    assert fit.success
    assert abs(fit.a1 - A1_PAPER) < A1_TOL
    assert abs(fit.a2 - A2_PAPER) < A2_TOL
    assert abs(fit.b - B_PAPER) < A1_TOL * J_PAPER + 5e-5  # B_PAPER itself is rounded
    assert fit.rms == pytest.approx(0.002, rel=0.08)
    # reported standard errors are consistent with the Monte Carlo spread
    assert 1.2e-4 < fit.a1_std < 4.6e-4
    assert 7e-4 < fit.a2_std < 2.9e-3


def test_fit_with_offset_and_start_time():
    # Encoder zero off by 15 mrad, record starting at t = 3 s with the rod moving.
    t = T_SWING + 3.0
    y = simulate_free_swing(0.5, 30.0, 0.3, t, noise_std=0.002, seed=11, omega0=0.4) + 0.015
    plain = fit_free_swing(t, y)
    fit = fit_free_swing(t, y, fit_offset=True)
    assert fit.b is None and plain.b is None
    assert fit.offset == pytest.approx(0.015, abs=1e-3)
    assert fit.a1 == pytest.approx(0.5, abs=3e-3)  # ~5x the reported a1_std 6.3e-4
    assert fit.a2 == pytest.approx(30.0, abs=1.8e-2)  # ~5x the reported a2_std 3.6e-3
    assert fit.omega0 == pytest.approx(0.4, abs=2e-2)
    assert fit.rms < plain.rms


def test_fit_robust_loss_with_outliers():
    y = simulate_free_swing(A1_PAPER, A2_PAPER, 0.4267, T_SWING, noise_std=0.002, seed=5)
    rng = np.random.default_rng(6)
    idx = rng.choice(y.size, 40, replace=False)
    y[idx] += rng.choice([-1, 1], 40) * 0.3  # 2 % of samples: encoder glitches
    lsq = fit_free_swing(T_SWING, y)
    rob = fit_free_swing(T_SWING, y, loss='soft_l1', f_scale=0.004)
    assert abs(rob.a1 - A1_PAPER) < A1_TOL
    assert abs(rob.a2 - A2_PAPER) < A2_TOL
    assert abs(rob.a1 - A1_PAPER) < abs(lsq.a1 - A1_PAPER)


def test_fit_overdamped_trace():
    t = np.linspace(0, 6, 600)
    y = simulate_free_swing(6.0, 5.0, 0.4, t, noise_std=0.001, seed=2)
    fit = fit_free_swing(t, y)
    assert math.isnan(fit.beta)
    assert fit.rms == pytest.approx(0.001, rel=0.15)
    # overdamped roots -1 and -5 are recovered
    roots = np.sort(np.roots([1.0, fit.a1, fit.a2]).real)
    assert roots == pytest.approx([-5.0, -1.0], abs=0.3)


@pytest.mark.parametrize(
    't, theta, J, match',
    [
        (np.arange(10.0), np.ones(9), None, 'same length'),
        (np.arange(9.0), np.ones(9), None, 'at least 10'),
        (np.r_[np.arange(9.0), np.nan], np.ones(10), None, r'^t must be finite'),
        (np.arange(10.0), np.r_[np.ones(9), np.nan], None, 'theta must be finite'),
        (np.r_[np.arange(9.0), 5.0], np.ones(10), None, 'increasing'),
        (np.ones((10, 2)), np.ones(10), None, 't must be 1-D'),
        (np.arange(10.0), np.ones(10), -1.0, 'J'),
    ],
)
def test_fit_validation(t, theta, J, match):
    with pytest.raises(ValueError, match=match):
        fit_free_swing(t, theta, J=J)


def test_simulate_validation():
    with pytest.raises(ValueError, match='noise_std'):
        simulate_free_swing(0.3, 33.0, 0.4, T_SWING, noise_std=-1.0)
    with pytest.raises(ValueError, match='t must'):
        simulate_free_swing(0.3, 33.0, 0.4, [])
