"""Tests for aeropend_plant.model: the pendulum of eq. 2.1 / eq. 1 and its RK4 integrator.

J θ'' = −k_g sin θ − b θ' + τ
"""

import itertools
import math

import numpy as np
import pytest

from aeropend_plant.model import Encoder, Pendulum, acceleration, rk4_step, rk4_step_lagged
from aeropend_plant.rig import load_rig, rig_defaults, rig_from_params

BREGANON = load_rig('breganon2021')
YAMANAKA = load_rig('yamanaka2024')


def undamped(name):
    p = dict(rig_defaults(name))
    p['b'] = 0.0
    if 'b_range' in p:
        p['b_range'] = [0.0, p['b_range'][1]]
    return rig_from_params(p)


def energy(rig, theta, omega):
    return 0.5 * rig.J * omega**2 + rig.k_g * (1.0 - math.cos(theta))


def simulate(rig, theta0, dt, t_end, tau=0.0, substeps=10):
    p = Pendulum(rig, theta=theta0, substeps=substeps)
    n = int(round(t_end / dt))
    out = np.empty(n + 1)
    out[0] = theta0
    for k in range(n):
        out[k + 1] = p.advance(tau, dt)[0]
    return out


def zero_crossings(x, dt):
    """Times of sign changes of x, linearly interpolated between samples."""
    s = np.signbit(x)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    return (idx + x[idx] / (x[idx] - x[idx + 1])) * dt


def test_acceleration_is_eq_2_1():
    rig = BREGANON
    theta, omega, tau = 0.7, -1.3, 0.25
    expected = (-rig.k_g * math.sin(theta) - rig.b * omega + tau) / rig.J
    assert acceleration(rig, theta, omega, tau) == pytest.approx(expected, rel=1e-15)
    # Downward rest is an equilibrium; gravity restores toward 0 from either side.
    assert acceleration(rig, 0.0, 0.0, 0.0) == 0.0
    assert acceleration(rig, 0.1, 0.0, 0.0) < 0.0 < acceleration(rig, -0.1, 0.0, 0.0)


@pytest.mark.parametrize('rig', [BREGANON, YAMANAKA], ids=['breganon', 'yamanaka'])
def test_small_angle_damped_period(rig):
    # Linearised eq. 2.1: θ'' + (b/J) θ' + (k_g/J) θ = 0, zeros exactly T/2 apart with
    # T = 2π / sqrt(k_g/J − (b/2J)^2).
    # Error budget (relative to T):
    #  - amplitude 0.01 rad: pendulum period grows by θ0²/16 = 6.3e-6 (and less as it decays);
    #  - RK4 at h = 1 ms / 10 = 1e-4 s: phase error ~ (ωh)^4/120 ~ 1e-15;
    #  - linear interpolation of a crossing: ~ (x''/x') dt²/8 ~ 1e-7 s per crossing, and
    #    the period comes from the span of 9+ crossings, so ~1e-8 relative.
    # rtol = 2e-5 covers these; ignoring damping would shift T by (b/2J)²/(2 k_g/J)
    # = 3.6e-4 (Breganon) / 1.3e-2 (Yamanaka), so the test sees b.
    wd = math.sqrt(rig.k_g / rig.J - (rig.b / (2 * rig.J)) ** 2)
    period = 2 * math.pi / wd
    dt = 1e-3
    x = simulate(rig, 0.01, dt, 6.0)
    tc = zero_crossings(x, dt)
    assert len(tc) >= 8
    measured = 2 * (tc[-1] - tc[0]) / (len(tc) - 1)
    assert measured == pytest.approx(period, rel=2e-5)
    # Individual half periods are equal too (zeros of e^{-σt} cos(ω_d t + φ)).
    assert np.ptp(np.diff(tc)) < 1e-5 * period


def test_small_angle_envelope_decays_at_b_over_2J():
    # Successive positive peaks shrink by exp(−(b/2J) T): checks b's magnitude, not just T.
    rig = YAMANAKA
    sigma = rig.b / (2 * rig.J)
    wd = math.sqrt(rig.k_g / rig.J - sigma**2)
    dt = 1e-3
    x = simulate(rig, 0.01, dt, 6.0)
    peaks = [k for k in range(1, len(x) - 1) if x[k] > x[k - 1] and x[k] >= x[k + 1] and x[k] > 0]
    ratio = x[peaks[3]] / x[peaks[2]]
    # Sampling a peak on a 1 ms grid: relative error ≤ (ωd dt)²/2 ~ 1e-5 per peak.
    assert ratio == pytest.approx(math.exp(-sigma * 2 * math.pi / wd), rel=5e-5)


def test_energy_conserved_without_friction():
    # b = 0: E = ½ J ω² + k_g (1 − cos θ) is invariant. RK4 is not symplectic; on the
    # linearised oscillator |R(iωh)|² = 1 − (ωh)⁶/72, so each step loses ~(ωh)⁶/72 of E.
    # dt = 10 ms (ω ≈ 5.7 rad/s, ωh ≈ 0.057) for 60 s = 6000 steps, ~50 periods at
    # θ0 = 1 rad: 6000 × 0.057⁶/72 ≈ 2.8e-6. Tolerance 1e-5 (round-off is ~1e-13).
    rig = undamped('breganon2021')
    assert rig.b == 0.0
    dt = 0.01
    p = Pendulum(rig, theta=1.0, substeps=1)
    e0 = energy(rig, p.theta, p.omega)
    worst = 0.0
    for _ in range(6000):
        p.advance(0.0, dt)
        worst = max(worst, abs(energy(rig, p.theta, p.omega) - e0) / e0)
    assert worst < 1e-5
    # And the drift is the integrator's: halving h cuts it by ~2^5 (h⁶ per step, 2× steps).
    p = Pendulum(rig, theta=1.0, substeps=2)
    for _ in range(6000):
        p.advance(0.0, dt)
    finer = abs(energy(rig, p.theta, p.omega) - e0) / e0
    assert finer < worst / 20


def test_friction_dissipates_energy():
    # With b > 0, dE/dt = −b ω² ≤ 0: energy never rises (to round-off) and falls overall.
    rig = BREGANON
    p = Pendulum(rig, theta=1.0, substeps=10)
    prev = e0 = energy(rig, p.theta, p.omega)
    for _ in range(2000):
        p.advance(0.0, 0.005)
        e = energy(rig, p.theta, p.omega)
        assert e <= prev + 1e-12 * e0
        prev = e
    # 10 s at σ = b/2J = 0.152 s⁻¹: amplitude ~ e^{-1.52}, energy ~ e^{-3.05} ≈ 0.047
    # (small-angle estimate; at 1 rad the decay rate differs by well under 5 %).
    assert prev / e0 == pytest.approx(math.exp(-2 * rig.b / (2 * rig.J) * 10.0), rel=0.05)


@pytest.mark.parametrize(
    'rig,tau',
    [(BREGANON, 0.3), (BREGANON, -0.6), (YAMANAKA, 0.0716)],
    ids=['breganon+', 'breganon-', 'yamanaka-u0'],
)
def test_static_equilibrium(rig, tau):
    # Constant τ < k_g: the rod settles at θ* = asin(τ/k_g). Starting from rest at 0 the
    # transient decays like e^{−σt}, σ = b/2J (0.152 or 0.754 s⁻¹); after 150 s / 40 s it is
    # below e^{−22} ~ 3e-10 of the initial offset.
    target = math.asin(tau / rig.k_g)
    t_end = 150.0 if rig is BREGANON else 40.0
    p = Pendulum(rig, substeps=2)
    for _ in range(int(t_end / 0.02)):
        p.advance(tau, 0.02)
    assert p.theta == pytest.approx(target, abs=1e-8)
    assert abs(p.omega) < 1e-8
    # Started exactly there it stays there.
    q = Pendulum(rig, theta=target, omega=0.0)
    for _ in range(100):
        q.advance(tau, 0.01)
    assert q.theta == pytest.approx(target, abs=1e-13)


def test_yamanaka_operating_point():
    # Yamanaka eq. 16: u0 = 0.0716 N m holds the rod at θ0 = 0.5236 rad (paper's precision).
    rig = YAMANAKA
    assert math.asin(0.0716 / rig.k_g) == pytest.approx(0.5236, abs=5e-4)


def test_deterministic_bit_identical():
    rng = np.random.default_rng(42)
    torques = rng.uniform(-0.8, 0.8, 500)
    runs = []
    for _ in range(2):
        p = Pendulum(BREGANON, theta=0.2, omega=-0.1, substeps=7)
        runs.append([p.advance(float(t), 0.01) for t in torques])
    assert runs[0] == runs[1]  # exact float equality, not approx
    # The result does depend on the torques (so the equality is not vacuous).
    p = Pendulum(BREGANON, theta=0.2, omega=-0.1, substeps=7)
    other = [p.advance(float(t) + 1e-9, 0.01) for t in torques]
    assert other != runs[0]


def test_advance_equals_substeps_of_rk4_step():
    p = Pendulum(BREGANON, theta=0.5, omega=0.3, substeps=4)
    theta, omega = 0.5, 0.3
    for _ in range(4):
        theta, omega = rk4_step(BREGANON, theta, omega, 0.1, 0.0025)
    assert p.advance(0.1, 0.01) == (theta, omega)
    assert (p.theta, p.omega) == (theta, omega)


def test_rk4_fourth_order_convergence():
    # One 2 s sample of the nonlinear pendulum at θ0 = 1 rad, τ = 0.1, with n substeps.
    # Global error ~ C h⁴: halving h divides it by 16. The asymptotic regime is reached for
    # h ≤ 0.02 s (ωh ≤ 0.11); allow 14..18 (log2 within 3.8..4.17). A 3rd-order method
    # would give 8, a 2nd-order one 4. Reference: h = 1e-4 s, error ~1e-15, far below
    # the smallest error compared (~4e-8).
    rig = undamped('breganon2021')

    def final(n):
        p = Pendulum(rig, theta=1.0, substeps=n)
        return p.advance(0.1, 2.0)

    ref = final(20000)[0]
    errs = [abs(final(n)[0] - ref) for n in (100, 200, 400)]
    for coarse, fine in itertools.pairwise(errs):
        assert 14.0 < coarse / fine < 18.0


def test_rk4_single_step_local_error_order_5():
    # Local error of one step ~ h⁵: halving h divides it by ~32 (allow 26..38).
    rig = BREGANON

    def exact(h):
        p = Pendulum(rig, theta=0.8, omega=0.5, substeps=2000)
        return np.array(p.advance(0.2, h))

    errs = []
    for h in (0.04, 0.02, 0.01):
        errs.append(np.max(np.abs(np.array(rk4_step(rig, 0.8, 0.5, 0.2, h)) - exact(h))))
    for coarse, fine in itertools.pairwise(errs):
        assert 26.0 < coarse / fine < 38.0


# --- encoder -------------------------------------------------------------------------


def test_encoder_quantization():
    counts = 4096
    enc = Encoder(counts_per_rev=counts)
    q = 2 * math.pi / counts
    assert enc.resolution == pytest.approx(q, rel=1e-15)
    for theta in np.linspace(-4.0, 4.0, 2001):
        m = enc.measure(float(theta))
        k = m / q
        assert abs(k - round(k)) < 1e-9  # an integer number of counts
        assert abs(m - theta) <= q / 2 + 1e-15  # nearest count
    assert enc.measure(0.0) == 0.0
    assert enc.measure(10 * q) == pytest.approx(10 * q, rel=1e-15)
    assert enc.measure(0.4 * q) == 0.0 and enc.measure(0.6 * q) == pytest.approx(q)


def test_encoder_ideal_passes_through():
    enc = Encoder()
    assert enc.resolution == 0.0
    for theta in (0.0, 1e-9, -2.5, math.pi):
        assert enc.measure(theta) == theta


def test_encoder_noise_seeded():
    a = Encoder(noise_std=0.01, seed=7)
    b = Encoder(noise_std=0.01, seed=7)
    c = Encoder(noise_std=0.01, seed=8)
    xa = [a.measure(0.5) for _ in range(10000)]
    xb = [b.measure(0.5) for _ in range(10000)]
    xc = [c.measure(0.5) for _ in range(10000)]
    assert xa == xb
    assert xa != xc
    # Sample statistics of N = 10⁴ draws: std error of the mean σ/√N = 1e-4, of the
    # standard deviation σ/√(2N) = 7e-5; bounds are ~5 standard errors.
    assert np.mean(xa) == pytest.approx(0.5, abs=5e-4)
    assert np.std(xa) == pytest.approx(0.01, rel=0.04)


def test_encoder_noise_then_quantization():
    counts = 1024
    q = 2 * math.pi / counts
    enc = Encoder(counts_per_rev=counts, noise_std=0.05, seed=1)
    for _ in range(200):
        k = enc.measure(1.0) / q
        assert abs(k - round(k)) < 1e-9


@pytest.mark.parametrize(
    'kwargs',
    [
        {'counts_per_rev': -1},
        {'noise_std': -0.1},
        {'noise_std': math.nan},
        {'noise_std': math.inf},
    ],
)
def test_encoder_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        Encoder(**kwargs)


# --- bad inputs ----------------------------------------------------------------------


@pytest.mark.parametrize('tau', [math.nan, math.inf, -math.inf])
def test_non_finite_torque_raises(tau):
    p = Pendulum(BREGANON, theta=0.1)
    with pytest.raises(ValueError, match='torque'):
        p.advance(tau, 0.01)
    assert (p.theta, p.omega) == (0.1, 0.0)  # state untouched


@pytest.mark.parametrize('substeps', [0, -1, 2.5])
def test_bad_substeps_raise(substeps):
    with pytest.raises(ValueError, match='substeps'):
        Pendulum(BREGANON, substeps=substeps)


@pytest.mark.parametrize('state', [(math.nan, 0.0), (0.0, math.inf)])
def test_non_finite_initial_state_raises(state):
    with pytest.raises(ValueError, match='finite'):
        Pendulum(BREGANON, theta=state[0], omega=state[1])


# --- thrust lag (rig motor_lag, issue 21) ----------------------------------------------


def lagged(name, motor_lag, **changes):
    return rig_from_params({**rig_defaults(name), 'motor_lag': motor_lag, **changes})


@pytest.mark.parametrize('substeps', [1, 10])
def test_thrust_follows_a_step_as_a_first_order_lag(substeps):
    # z' = (tau - z)/T from rest: z(t) = tau (1 - e^(-t/T)), exactly at every sample
    # (the lag is integrated in closed form), so 63.2 % after one time constant.
    T, dt, tau = 0.05, 1e-3, 0.4
    p = Pendulum(lagged('breganon2021', T), theta=math.pi, substeps=substeps)
    z = []
    for _ in range(200):
        p.advance(tau, dt)
        z.append(p.thrust)
    t = dt * np.arange(1, 201)
    np.testing.assert_allclose(z, tau * (1.0 - np.exp(-t / T)), rtol=1e-13, atol=1e-16)
    assert z[49] / tau == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)  # t = T


def test_lagged_rod_matches_an_independent_ode_solution():
    # The rod and the thrust as one 3-state ODE, solved by scipy to 1e-12: the RK4 with
    # the exact thrust at its stage times is 4th order, 1e-9 rad at 10 substeps of 1 ms.
    from scipy.integrate import solve_ivp

    rig = lagged('breganon2021', 0.05)
    d, taus = 0.003, [0.2, -0.3, 0.5, 0.0]

    def f(_t, x, tau):
        theta, omega, z = x
        return [omega, acceleration(rig, theta, omega, z + d), (tau - z) / rig.motor_lag]

    p = Pendulum(rig, theta=0.3, omega=-0.2, substeps=10)
    x = [0.3, -0.2, 0.0]
    for tau in taus:
        for _ in range(100):
            p.advance(tau, 1e-3, d)
        x = solve_ivp(f, (0.0, 0.1), x, args=(tau,), rtol=1e-12, atol=1e-14, method='DOP853').y[
            :, -1
        ]
        assert (p.theta, p.omega, p.thrust) == pytest.approx(tuple(x), abs=1e-9)


def test_lag_far_below_a_substep_is_the_instant_thrust():
    # T -> 0 with the thrust at the torque: the lagged arithmetic is the unlagged one, bit
    # for bit (e^(-h/T) underflows to 0). (A torque that changes at a sample is felt from
    # the second RK4 stage on, the first seeing the thrust the rod really had: accurate
    # once T spans a few substeps, 0.1 ms at the plant's defaults.)
    fast, instant = Pendulum(lagged('yamanaka2024', 1e-9), 0.5), Pendulum(YAMANAKA, 0.5)
    fast.thrust = 0.15
    for _ in range(300):
        fast.advance(0.15, 1e-3)
        instant.advance(0.15, 1e-3)
    assert (fast.theta, fast.omega) == (instant.theta, instant.omega)
    assert fast.thrust == instant.thrust == 0.15
    assert abs(fast.theta - 0.5) > 0.01  # it moved


def test_no_lag_keeps_the_old_arithmetic_with_a_disturbance():
    # motor_lag 0 (the shipped rigs): advance(tau, dt, d) is rk4_step on tau + d, as the
    # plant node computed it before the lag existed.
    p = Pendulum(BREGANON, theta=2.0, omega=0.1, substeps=3)
    p.advance(0.25, 1e-3, -0.004)
    theta, omega = 2.0, 0.1
    for _ in range(3):
        theta, omega = rk4_step(BREGANON, theta, omega, 0.25 + -0.004, 1e-3 / 3)
    assert (p.theta, p.omega) == (theta, omega)
    assert p.thrust == 0.25  # the motors' torque, without the disturbance


def test_lagged_step_with_no_gap_is_rk4_step():
    # Thrust already at the torque: rk4_step_lagged is rk4_step on it (no lag to follow).
    got = rk4_step_lagged(BREGANON, 1.0, 0.5, 0.3, 0.3, 1e-4, 0.99, 0.98)
    assert got[:2] == rk4_step(BREGANON, 1.0, 0.5, 0.3, 1e-4) and got[2] == 0.3


def test_non_finite_initial_thrust_raises():
    with pytest.raises(ValueError, match='finite'):
        Pendulum(BREGANON, thrust=math.nan)
