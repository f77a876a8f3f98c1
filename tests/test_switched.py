"""Tests of aeropend_control.switched against Yamanaka et al. (2024), eq. 1-17.

Run: cd /work/main && PYTHONPATH=src/aeropend_control:src/aeropend_plant:src/aeropend_msgs_util \
     .venv/bin/python -m pytest tests/test_switched.py -q
Expected numbers come from the paper (eq. 8, 15, 16, 17, Table 1) or from independent
computations in this file; the module's own results are never fed back as expectations.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from aeropend_control import switched as sw
from aeropend_plant.rig import load_rig

# Table 1 and the intervals above eq. 7, typed in here independently of the rig file.
L1, L2, M1, M2, I_TAB, B_TAB, G, TH0 = (
    0.20185,
    0.08548,
    0.11827,
    0.10859,
    0.0065,
    0.0098,
    9.81,
    0.5236,
)
BOX = {
    'L1': (0.1817, 0.2220),
    'L2': (0.0769, 0.0940),
    'm1': (0.1065, 0.1301),
    'm2': (0.0977, 0.1194),
    'I': (0.0058, 0.0071),
    'b': (0.0088, 0.0108),
}
K_EQ15 = np.array(
    [
        [0.2865, 0.0534, 0.5174],
        [0.3278, 0.0640, 0.6242],
        [0.2874, 0.0499, 0.5187],
        [0.3223, 0.0596, 0.6169],
        [0.1466, 0.0518, 0.5010],
        [0.1968, 0.0648, 0.6332],
        [0.1439, 0.0473, 0.4943],
        [0.1829, 0.0587, 0.6109],
    ]
)
SEGMENTS = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0]
U0_NOMINAL = G * (M1 * L1 - M2 * L2) * math.sin(TH0)  # eq. 16


@pytest.fixture(scope='module')
def yam():
    return load_rig('yamanaka2024')


@pytest.fixture(scope='module')
def breg():
    return load_rig('breganon2021')


@pytest.fixture(scope='module')
def designed():
    return sw.design_switched(sw.printed_vertices())


@pytest.fixture(scope='module')
def published():
    return sw.published_design()


@pytest.fixture(scope='module')
def report():
    return sw.check_published_gains()


@pytest.fixture(scope='module')
def eq17_runs(yam, published):
    runs = {}
    for name, u0 in (('nominal', None), ('min', sw.U0_MIN), ('max', sw.U0_MAX)):
        c = sw.SwitchedController(published, u0=u0)
        runs[name] = sw.simulate(yam, c, sw.reference_eq17, 50.0, 1e-3, theta_init=0.0)
    return runs


# ----------------------------------------------------------------- module hygiene
def test_module_is_ros_free():
    code = (
        'import sys; import aeropend_control.switched; '
        'sys.exit(1 if "rclpy" in sys.modules else 0)'
    )
    assert subprocess.run([sys.executable, '-c', code], env=os.environ).returncode == 0


# ----------------------------------------------------------------- model (eq. 1-6)
def test_augmented_matrices_eq6(yam):
    A, B = sw.augmented_matrices(yam.k_g, yam.J, yam.b, TH0)
    a21 = (G / I_TAB) * (-M1 * L1 + M2 * L2) * math.cos(TH0)  # eq. 3 as printed
    assert A[1, 0] == pytest.approx(a21, rel=1e-12)
    assert A[1, 1] == pytest.approx(-B_TAB / I_TAB)
    assert B[1, 0] == pytest.approx(1 / I_TAB)
    np.testing.assert_array_equal(A[0], [0, 1, 0])
    np.testing.assert_array_equal(A[2], [1, 0, 0])  # ξ' = x1 (− r0)
    np.testing.assert_array_equal(B[[0, 2], 0], [0, 0])


def test_u0_eq16(yam):
    assert sw.u0_nominal(yam.k_g, TH0) == pytest.approx(U0_NOMINAL, rel=1e-12)
    assert round(U0_NOMINAL, 4) == 0.0716  # Sec. 4
    # box extremes, computed here by brute force over the printed intervals
    vals = [
        G * (m1 * l1 - m2 * l2) * math.sin(TH0)
        for l1, l2, m1, m2 in itertools.product(BOX['L1'], BOX['L2'], BOX['m1'], BOX['m2'])
    ]
    assert sw.u0_range(yam, 'intervals') == pytest.approx((min(vals), max(vals)))
    lo, hi = sw.u0_range(yam, 'paper', g=9.8)
    assert (round(lo, 4), round(hi, 4)) == (sw.U0_MIN, sw.U0_MAX)


# ----------------------------------------------------------------- vertices (eq. 7-8)
def test_paper_reading_reproduces_eq8(yam):
    Iu, disagreement = sw.unrounded_inertia_from_print()
    assert Iu == pytest.approx(0.006494, abs=5e-7)
    assert disagreement < 1e-6  # both printed b2 values imply the same I
    poly = sw.vertices_paper_reading(yam)
    assert len(poly) == 8
    b2 = poly.B[:, 1, 0]
    np.testing.assert_allclose(b2[0::2], 139.9890, atol=5e-5)  # B1 = B3 = B5 = B7
    np.testing.assert_allclose(b2[1::2], 171.0977, atol=5e-5)  # B2 = B4 = B6 = B8
    a21, a22 = poly.A[:, 1, 0], poly.A[:, 1, 1]
    for i in range(0, 8, 2):  # A1 = A2, A3 = A4, ...
        np.testing.assert_array_equal(poly.A[i], poly.A[i + 1])
    np.testing.assert_allclose(a22[[0, 1, 4, 5]], -1.2347, atol=5e-5)
    np.testing.assert_allclose(a22[[2, 3, 6, 7]], -1.8444, atol=5e-5)
    # a21 is only reproduced to ~3e-4 relative (see explain_printed_vertices)
    np.testing.assert_allclose(a21[:4], -9.6341, rtol=5e-4)
    np.testing.assert_allclose(a21[4:], -31.0361, rtol=5e-4)
    # independent: ±10 % box on Table 1 values, rounded I
    box = [(v * 0.9, v * 1.1) for v in (L1, L2, M1, M2, I_TAB)]
    vals = [
        (G / i) * (-m1 * l1 + m2 * l2) * math.cos(TH0)
        for l1, l2, m1, m2, i in itertools.product(*box)
    ]
    assert a21[0] == pytest.approx(max(vals), rel=1e-12)
    assert a21[4] == pytest.approx(min(vals), rel=1e-12)
    printed = sw.printed_vertices()
    np.testing.assert_allclose(poly.A, printed.A, rtol=5e-4, atol=1e-12)
    np.testing.assert_allclose(poly.B, printed.B, rtol=1e-6)


def test_interval_reading_is_not_eq8(yam):
    poly = sw.vertices_from_intervals(yam)
    b2 = poly.B[:, 1, 0]
    np.testing.assert_allclose(b2[0::2], 1 / 0.0071)  # 140.85, not 139.99
    np.testing.assert_allclose(b2[1::2], 1 / 0.0058)  # 172.41, not 171.10
    vals = [
        (G / i) * (-m1 * l1 + m2 * l2) * math.cos(TH0)
        for l1, l2, m1, m2, i in itertools.product(
            BOX['L1'], BOX['L2'], BOX['m1'], BOX['m2'], BOX['I']
        )
    ]
    assert poly.A[0, 1, 0] == pytest.approx(max(vals))  # -9.7251
    assert poly.A[7, 1, 0] == pytest.approx(min(vals))  # -31.3009
    assert poly.A[0, 1, 1] == pytest.approx(-0.0088 / 0.0071)
    assert poly.A[2, 1, 1] == pytest.approx(-0.0108 / 0.0058)
    rep = sw.explain_printed_vertices(yam)['readings']
    assert rep['intervals']['b2_rel_err'] > 5e-3 and rep['intervals']['a21_rel_err'] > 5e-3
    assert rep['paper']['b2_abs_err'] < 5e-5 and rep['paper']['a22_abs_err'] < 5e-5
    assert rep['paper']['a21_rel_err'] < rep['paper_a21_unrounded_I']['a21_rel_err']


# ----------------------------------------------------------------- LMIs (Theorems 1-2)
def test_lmi_feasible_at_beta_2_and_certified(designed):
    d = designed
    assert d.solver == 'CLARABEL' and d.status == 'optimal'
    assert d.solve_time_s > 0 and d.setup_time_s > 0
    assert d.gains.shape == (8, 3) and d.P.shape == (3, 3)
    assert (d.beta, d.eta, d.eta_x) == (2.0, 11.0, 13.0)
    np.testing.assert_allclose(d.P, d.P.T)
    eig_p = np.linalg.eigvalsh(d.P)
    assert eig_p.min() > 0 and eig_p.max() < 13.0  # X > I/η_x  ⇔  P < η_x I
    M = d.gains @ d.X  # M_i = K_i X
    assert np.max(np.sum(M**2, axis=1)) < 11.0  # M_i M_iᵀ < η
    assert np.max(np.sum(d.gains**2, axis=1)) <= 11.0 * 13.0**2
    # every vertex, its own gain: eigenvalues left of -β (necessary for eq. 10 (i))
    eig = sw.closed_loop_eigenvalues(d.vertices, d.gains)
    assert eig.shape == (8, 8, 3)
    for i in range(8):
        direct = np.linalg.eigvals(d.vertices.A[i] - d.vertices.B[i] @ d.gains[i : i + 1])
        assert direct.real.max() < -2.0
        np.testing.assert_allclose(np.sort_complex(eig[i, i]), np.sort_complex(direct))
    # LMI certificates: with the design's own P, and with X free
    assert sw.certified_decay_rate(d.vertices, d.gains, d.P) >= 2.0 - 1e-7
    assert sw.certified_decay_rate(d.vertices, d.gains) >= 2.0


def test_lmi_certificate_against_lyapunov_inequality(designed):
    """Independent check of the P-fixed certificate: eq. 10 multiplied by P on both sides."""
    d, beta = designed, sw.certified_decay_rate(designed.vertices, designed.gains, designed.P)
    A, B, K, P = d.vertices.A, d.vertices.B, d.gains, d.P
    worst = -np.inf
    for i in range(8):
        G_ = A[i] - B[i] @ K[i : i + 1]
        worst = max(worst, np.linalg.eigvalsh(G_.T @ P + P @ G_ + 2 * (beta - 1e-6) * P).max())
        for j in range(i + 1, 8):
            H = A[i] - B[i] @ K[j : j + 1] + A[j] - B[j] @ K[i : i + 1]
            worst = max(worst, np.linalg.eigvalsh(H.T @ P + P @ H + 4 * (beta - 1e-6) * P).max())
    assert worst < 0


def test_lmi_infeasible_beta_raises_with_status():
    with pytest.raises(sw.DesignError) as exc:
        sw.design_switched(sw.printed_vertices(), beta=1000.0, eta=11.0, eta_x=13.0)
    assert exc.value.status == 'infeasible'
    assert exc.value.solver == 'CLARABEL'
    assert 'infeasible' in str(exc.value)


def test_solver_fallback_and_failure():
    d = sw.design_switched(sw.printed_vertices(), solver='NO_SUCH_SOLVER', fallback='SCS')
    assert d.solver == 'SCS'
    assert sw.certified_decay_rate(d.vertices, d.gains, d.P) >= 2.0 - 1e-5
    with pytest.raises(sw.DesignError) as exc:
        sw.design_switched(sw.printed_vertices(), solver='NO_SUCH_SOLVER', fallback=None)
    assert exc.value.status == 'solver_error'


def test_design_for_both_rigs(yam, breg):
    d = sw.design_for_rig(yam)
    assert d.theta0 == pytest.approx(TH0) and d.u0 == pytest.approx(U0_NOMINAL)
    assert sw.certified_decay_rate(d.vertices, d.gains) >= 2.0
    db = sw.design_for_rig(breg)
    assert db.theta0 == pytest.approx(math.pi / 4)
    assert db.u0 == pytest.approx(breg.k_g * math.sin(math.pi / 4))
    assert db.vertices.B[0, 1, 0] == pytest.approx(1 / (1.1 * breg.J))
    assert sw.certified_decay_rate(db.vertices, db.gains) >= 2.0
    assert sw.certified_decay_rate(db.vertices, db.gains, db.P) >= 2.0 - 1e-7
    # the paper's (η, η_x) = (11, 13) do not fit the two-propeller rig at β = 2
    with pytest.raises(sw.DesignError) as exc:
        sw.design_for_rig(breg, eta=11.0, eta_x=13.0)
    assert exc.value.status == 'infeasible'


# ----------------------------------------------------------------- published gains (eq. 15)
def test_published_gains_preset():
    np.testing.assert_array_equal(sw.published_gains(), K_EQ15)


def test_published_gains_check_printed_order(report):
    rep = report['orderings']['printed']
    # independent eigenvalues from the printed eq. 8 numbers
    a21, a22, b2 = (-9.6341, -31.0361), (-1.2347, -1.8444), (139.9890, 171.0977)
    abscissa = []
    for i in range(8):
        A = np.array([[0, 1, 0], [a21[i >> 2 & 1], a22[i >> 1 & 1], 0], [1, 0, 0]])
        B = np.array([[0], [b2[i & 1]], [0]])
        abscissa.append(np.linalg.eigvals(A - B @ K_EQ15[i : i + 1]).real.max())
    np.testing.assert_allclose(rep['diag_abscissa'], abscissa, atol=1e-9)
    assert rep['slow_vertices'] == [1, 5, 7]
    assert rep['diag_abscissa'][0] == pytest.approx(-1.99, abs=0.005)
    assert rep['diag_abscissa'][4] == pytest.approx(-1.77, abs=0.005)
    assert rep['diag_abscissa'][6] == pytest.approx(-1.76, abs=0.005)
    assert rep['feasible_at_beta'] is False and rep['status_at_beta'] == 'infeasible'
    assert rep['feasible_theorem2'] is False
    assert rep['certified_beta'] == pytest.approx(1.756, abs=0.005)
    assert rep['certified_beta'] <= rep['spectral_bound'] + 1e-6
    with pytest.raises(sw.DesignError):
        sw.published_design(ordering='printed')


def test_published_gains_check_swapped_order(report):
    rep = report['orderings']['b_swapped']
    assert rep['slow_vertices'] == []
    assert max(rep['diag_abscissa']) < -2.0
    assert rep['feasible_at_beta'] is True and rep['feasible_theorem2'] is True
    assert rep['certified_beta'] == pytest.approx(2.15, abs=0.01)
    assert rep['certified_beta'] <= rep['spectral_bound'] + 1e-6
    assert report['consistent'] == ['b_swapped']
    # of the 8 relabelings of the binary vertex digits, the B swap is the best one
    best = max(report['relabelings'], key=report['relabelings'].get)
    assert best == (0, 0, 1)


def test_published_design_certificate(published):
    assert sw.certified_decay_rate(published.vertices, published.gains, published.P) >= 2.0 - 1e-7
    assert np.linalg.eigvalsh(published.P).max() < 13.0


# ----------------------------------------------------------------- switching law (eq. 12-14)
def test_switching_functions_eq14():
    rng = np.random.default_rng(1)
    P = np.array([[2.0, 0.3, 0.5], [0.3, 1.0, 0.2], [0.5, 0.2, 3.0]])
    x = rng.normal(size=3)
    f = sw.switching_functions(x, P, K_EQ15)
    expected = [-(x @ P @ np.array([0, 1, 0])) * (k @ x) for k in K_EQ15]
    np.testing.assert_allclose(f, expected)
    # B̄(α) = B0 / I: the argmin does not depend on I (eq. 14)
    f_b = [-(x @ P @ np.array([0, 1 / 0.0058, 0])) * (k @ x) for k in K_EQ15]
    assert int(np.argmin(f_b)) == sw.switching_index(f)


def test_fast_law_equals_the_numpy_reference(published):
    # The controller's plain-float law (run at 1 kHz) and the vectorized eq. 14 functions
    # (for notebooks and tests) are one law: same σ at random states, with and without
    # hysteresis, from every current index.
    rng = np.random.default_rng(7)
    for band in (0.0, 0.01, 0.5):
        c = sw.SwitchedController(published, hysteresis=band)
        for _ in range(300):
            x = rng.normal(scale=[0.3, 2.0, 0.2])
            current = int(rng.integers(len(K_EQ15)))
            sigma, f, _ = c._law(tuple(x), current)
            ref_f = sw.switching_functions(x, published.P, published.gains)
            np.testing.assert_allclose(f, ref_f, rtol=1e-12, atol=1e-15)
            V = float(x @ published.P @ x)
            assert sigma == sw.switching_index(ref_f, current, band, V)


def test_tie_rule_smallest_index(published):
    assert sw.switching_index(np.array([1.0, -2.0, 0.0, -2.0, -2.0])) == 1  # 0-based
    # x̂ = 0 (θ = θ0, r = θ0): every f_i = 0, σ = 1
    c = sw.SwitchedController(published)
    u, sigma = c.step(TH0, 0.0, TH0)
    assert sigma == 1 and u == pytest.approx(published.u0)
    # duplicate gains: K3 = K5 = K7 is the largest K x̂ ⇒ ties among 3, 5, 7 → σ = 3
    K = K_EQ15.copy()
    K[2] = K[4] = K[6] = K.max(axis=0) + 0.1
    c = sw.SwitchedController(gains=K, P=np.eye(3), u0=0.0, theta0=0.0)
    _, sigma = c.step(0.1, 0.5, 0.1)  # s = B0ᵀ P x̂ = 0.5 > 0 → argmax K x̂
    assert sigma == 3
    # with hysteresis the current index is kept on ties too
    c = sw.SwitchedController(gains=K, P=np.eye(3), u0=0.0, theta0=0.0, hysteresis=0.1)
    assert c.step(0.1, 0.5, 0.1)[1] == 3


def test_controller_reference_and_integrator(published):
    """r0 = r − θ0: the integrator sees θ − r; u = u0 − K_σ x̂; forward Euler ξ."""
    dt = 1e-3
    c = sw.SwitchedController(published, dt=dt)
    u, s = c.step(0.40, 0.0, 0.30)
    x = np.array([0.40 - TH0, 0.0, 0.0])
    assert u == pytest.approx(published.u0 - K_EQ15[s - 1] @ x)
    assert c.xi == pytest.approx(dt * (0.40 - 0.30))  # θ − r, not θ − θ0 − r
    u2, s2 = c.step(0.40, 0.0, 0.30)
    x2 = np.array([0.40 - TH0, 0.0, dt * 0.10])
    assert u2 == pytest.approx(published.u0 - K_EQ15[s2 - 1] @ x2)
    ct = sw.SwitchedController(published, dt=dt, integrator='trapezoid')
    ct.step(0.40, 0.0, 0.30)
    ct.step(0.42, 0.0, 0.30)
    assert ct.xi == pytest.approx(dt / 2 * (0.10 + 0.12))


def test_velocity_estimators(published):
    dt, rate = 1e-3, 0.7
    for kw in ({}, {'velocity_tau': 0.005}, {'velocity_tau': 0.005, 'velocity_method': 'tustin'}):
        c = sw.SwitchedController(published, dt=dt, **kw)
        for k in range(400):
            c.step(0.3 + rate * k * dt, None, 0.3)
        assert c.omega_hat == pytest.approx(rate, rel=1e-6), kw
        assert c.last_state[1] == pytest.approx(rate, rel=1e-6)
    c = sw.SwitchedController(published, dt=dt)
    c.step(0.3, None, 0.3)
    c.step(0.3 + 1e-4, None, 0.3)
    assert c.omega_hat == pytest.approx(1e-4 / dt)  # plain backward difference
    c.step(0.3, 5.0, 0.3)  # a measured θ' overrides
    assert c.last_state[1] == 5.0


# ----------------------------------------------------------------- eq. 17 tracking
def test_reference_eq17():
    assert sw.reference_eq17(0.0) == sw.reference_eq17(10.0) == 0.3490
    assert sw.reference_eq17(10.001) == sw.reference_eq17(19.999) == 0.5235
    assert sw.reference_eq17(20.0) == sw.reference_eq17(30.0) == 0.3490
    assert sw.reference_eq17(30.5) == sw.reference_eq17(40.0) == 0.5235
    assert sw.reference_eq17(40.5) == sw.reference_eq17(50.0) == 0.3490


@pytest.mark.parametrize('case, limit', [('nominal', 1.0), ('min', 1.0), ('max', 3.5)])
def test_eq17_tracking_published_gains(eq17_runs, yam, case, limit):
    res = eq17_runs[case]
    assert len(res.t) == 50000 and res.t[1] - res.t[0] == pytest.approx(1e-3)
    m = sw.segment_metrics(res, SEGMENTS, theta_init=0.0)
    # independent overshoot of steps 2..5 from the raw arrays
    for k, seg in enumerate(m[1:], start=1):
        sel = (res.t >= SEGMENTS[k]) & (res.t < SEGMENTS[k + 1])
        r_to, r_from = sw.reference_eq17(SEGMENTS[k] + 1), sw.reference_eq17(SEGMENTS[k] - 1)
        step = r_to - r_from
        over = max(0.0, np.max((res.theta[sel] - r_to) * np.sign(step))) / abs(step) * 100
        assert seg['overshoot_pct'] == pytest.approx(over)
        assert seg['overshoot_pct'] <= limit, (case, k, seg)
    for seg in m:
        assert seg['sse'] < 1e-4, (case, seg)
    # the first step from θ(0) = 0 is the large transient
    assert 40.0 < m[0]['overshoot_pct'] < 90.0
    # σ visits several gains
    frac = sw.sigma_fractions(res.sigma)
    assert frac.sum() == pytest.approx(1.0)
    assert np.count_nonzero(frac > 0.005) >= 3
    # the single propeller never pulls backwards and never exceeds τ_max
    assert res.u.min() >= 0.0 and res.u.max() <= yam.tau_max


def test_eq17_overshoot_ordering(eq17_runs):
    """u0 errors: u0max overshoots most, the first step grows with u0."""
    first = {
        k: sw.segment_metrics(r, SEGMENTS, theta_init=0.0)[0]['overshoot_pct']
        for k, r in eq17_runs.items()
    }
    assert first['min'] < first['nominal'] < first['max']
    later = {
        k: max(s['overshoot_pct'] for s in sw.segment_metrics(r, SEGMENTS, 0.0)[1:])
        for k, r in eq17_runs.items()
    }
    assert later['max'] > 2.0 > later['nominal'] and later['max'] > later['min']


# ----------------------------------------------------------------- chattering, hysteresis
def _hold(t):
    return 0.3490


@pytest.fixture(scope='module')
def chatter_runs(yam, published):
    out = {}
    for label, band, mv in (
        ('h0_meas', 0.0, True),
        ('h0_est', 0.0, False),
        ('h1e-3', 1e-3, False),
        ('h1e-2', 1e-2, False),
    ):
        c = sw.SwitchedController(published, hysteresis=band)
        out[label] = sw.simulate(yam, c, _hold, 10.0, 1e-3, measure_velocity=mv)
    return out


def test_chattering_without_hysteresis(chatter_runs):
    meas = sw.chattering(chatter_runs['h0_meas'], 5.0, 10.0)
    est = sw.chattering(chatter_runs['h0_est'], 5.0, 10.0)
    assert 900.0 < meas['switches_per_s'] <= 1000.0  # nearly every sample
    assert 400.0 < est['switches_per_s'] < 600.0  # backward difference: every 2nd
    for ch in (meas, est):
        assert 0.02 < ch['ripple_pp'] < 0.04  # N m
        assert len(ch['sigmas']) == 2


def test_hysteresis_reduces_switching(chatter_runs, published):
    base = sw.chattering(chatter_runs['h0_est'], 5.0, 10.0)
    small = sw.chattering(chatter_runs['h1e-3'], 5.0, 10.0)
    large = sw.chattering(chatter_runs['h1e-2'], 5.0, 10.0)
    assert small['switches_per_s'] < 0.25 * base['switches_per_s']
    assert large['switches_per_s'] == 0.0 and large['ripple_pp'] < 1e-4
    tail = np.abs(chatter_runs['h1e-2'].theta[-1000:] - 0.3490).max()
    assert tail < 1e-4
    # the price: the guaranteed decay rate drops by g_max · band
    g_max = published.vertices.g_max
    assert sw.hysteresis_decay_bound(2.0, 1e-2, g_max) == pytest.approx(2.0 - 1e-2 * g_max)


# ----------------------------------------------------------------- bad inputs
def test_bad_inputs(yam, breg, published):
    poly = sw.printed_vertices()
    with pytest.raises(ValueError):
        sw.design_switched(poly, beta=-1.0)
    with pytest.raises(ValueError):
        sw.design_switched(poly, beta=float('nan'))
    with pytest.raises(ValueError):
        sw.design_switched(poly, eta=11.0, eta_x=None)
    with pytest.raises(ValueError):
        sw.design_switched(poly, eta=-1.0, eta_x=13.0)
    with pytest.raises(ValueError):
        sw.design_switched([(np.eye(3), np.ones((2, 1)))])
    with pytest.raises(ValueError):
        sw.certified_decay_rate(poly, np.ones((7, 3)))
    with pytest.raises(ValueError):
        sw.certified_decay_rate(poly, K_EQ15, P=-np.eye(3))
    with pytest.raises(ValueError):
        sw.closed_loop_eigenvalues(poly, np.full((8, 3), np.nan))
    with pytest.raises(ValueError):
        sw.vertices_from_intervals(breg)  # no intervals on that rig
    with pytest.raises(ValueError):
        sw.vertices_paper_reading(yam, rel=1.5)
    with pytest.raises(ValueError):
        sw.polytope_vertices((-1.0, -2.0), (-1.0, 0.0), (1.0, 2.0))
    with pytest.raises(ValueError):
        sw.polytope_vertices((-2.0, -1.0), (-1.0, 0.0), (-1.0, 2.0))
    with pytest.raises(ValueError):
        sw.augmented_matrices(1.0, 0.0, 0.1, 0.5)
    with pytest.raises(ValueError):
        sw.SwitchedController(published, hysteresis=-0.1)
    with pytest.raises(ValueError):
        sw.SwitchedController(published, velocity_method='tustin')  # needs τ > 0
    with pytest.raises(ValueError):
        sw.SwitchedController(published, dt=0.0)
    with pytest.raises(ValueError):
        sw.SwitchedController(gains=K_EQ15)  # no P
    with pytest.raises(ValueError):
        sw.SwitchedController(gains=K_EQ15, P=np.eye(3), theta0=0.5)  # no u0
    with pytest.raises(ValueError):
        sw.SwitchedController(published, gains=K_EQ15)
    c = sw.SwitchedController(published)
    with pytest.raises(ValueError):
        c.step(float('nan'), None, 0.3)
    with pytest.raises(ValueError):
        c.step(0.3, None, float('inf'))
    with pytest.raises(ValueError):
        sw.simulate(yam, c, _hold, 1.0, dt=2e-3)  # dt mismatch
    with pytest.raises(ValueError):
        sw.simulate(yam, c, _hold, 1.0, actuator='magic')
    with pytest.raises(ValueError):
        sw.published_design(ordering='sideways')


# ----------------------------------------------------------------- anti-windup (ours)
def _outage_run(
    yam, published, anti_windup: bool, r=0.5235, off=(10.0, 11.0), t_end=30.0, dt=1e-3
):
    """At rest at r, the motors off for a second, then back: the loop of the switched
    node with its anti-windup rule (the applied torque short of the command by more than
    0.01 N m for 3 samples in a row: ``controller_node``), written out independently."""
    from aeropend_control.simulation.closed_loop import actuator_for
    from aeropend_plant.model import Pendulum

    c = sw.SwitchedController(published, dt=dt)
    apply = actuator_for(yam)
    plant = Pendulum(yam, r, 0.0, 10)
    limited = run = last = 0
    theta = np.empty(int(round(t_end / dt)))
    for k in range(len(theta)):
        theta[k] = plant.theta
        u, _ = c.step(plant.theta, None, r, limited if anti_windup else 0)
        tau = 0.0 if off[0] <= k * dt < off[1] else apply(u)
        short = 0 if abs(u - tau) <= 0.01 else (1 if u > tau else -1)
        run = run + 1 if short and short == last else (1 if short else 0)
        last, limited = short, (short if run >= 3 else 0)
        plant.advance(tau, dt)
    t = np.arange(len(theta)) * dt
    return float(np.max(theta[t >= off[1]])) - r


def test_conditional_integration_stops_the_windup_of_a_motor_outage(yam, published):
    """Issue 21's case, computed independently there: a 1 s motor outage at r = 0.5235
    with the published gains winds ξ up, and the rod overshoots by +0.83 rad once the
    motors are back; with conditional integration by +0.13 rad (to 0.01 rad: RK4 on
    the same model, the independent figures given to two decimals)."""
    assert _outage_run(yam, published, False) == pytest.approx(0.83, abs=0.01)
    assert _outage_run(yam, published, True) == pytest.approx(0.13, abs=0.01)


def test_output_bounds_never_act_on_the_papers_profile(yam, published):
    """u_limits of ±τ_max (what the node uses: the most the motors give) change nothing
    in the eq. 17 runs, bit for bit: their commands stay within -0.0015..0.277 N m."""
    for u0 in (None, sw.U0_MIN, sw.U0_MAX):
        free = sw.simulate(
            yam, sw.SwitchedController(published, u0=u0), sw.reference_eq17, 50.0, 1e-3
        )
        bounded = sw.simulate(
            yam,
            sw.SwitchedController(published, u0=u0, u_limits=(-yam.tau_max, yam.tau_max)),
            sw.reference_eq17,
            50.0,
            1e-3,
        )
        np.testing.assert_array_equal(free.u_cmd, bounded.u_cmd)
        np.testing.assert_array_equal(free.theta, bounded.theta)


@pytest.mark.parametrize('integrator', ['forward', 'trapezoid'])
def test_a_controller_left_with_a_large_error_stays_within_its_bounds(published, integrator):
    """A standby controller that nothing tracks (issue 26: one wound up to 369.9 N m with
    the rod 2 rad off): with u_limits its output stays at the bound and ξ stops where
    the output reached it, so the error going away brings the output back within a
    few samples; without, ξ integrates the whole error."""
    lo, hi = -0.3, 0.3
    free = sw.SwitchedController(published, integrator=integrator)
    bounded = sw.SwitchedController(published, u_limits=(lo, hi), integrator=integrator)
    for _ in range(100_000):  # 100 s at 0.5 rad below the reference
        u_free, _ = free.step(0.0235, None, 0.5235)
        u, _ = bounded.step(0.0235, None, 0.5235)
        assert lo <= u <= hi
    assert u == hi and u_free > 10.0 and free.xi < -45.0
    assert -1.0 < bounded.xi < 0.0  # (where the output reached 0.3 N m)
    back = [bounded.step(0.5235, None, 0.5235)[0] for _ in range(200)]
    still = [free.step(0.5235, None, 0.5235)[0] for _ in range(200)]
    assert lo < back[-1] < hi - 0.1 and still[-1] > 10.0  # (it unwinds for 100 s)


def test_iterating_a_polytope_with_fewer_inputs_than_vertices_raises():
    """Iterating yields (A_i, B_i) pairs; a polytope built by hand with a B missing raises
    (zip strict) rather than silently dropping a vertex from every LMI built over it."""
    poly = sw.printed_vertices()
    assert len(list(poly)) == 8
    short = sw.Polytope(poly.A, poly.B[:-1], poly.a21, poly.a22, poly.b2)
    with pytest.raises(ValueError, match='zip'):
        list(short)
