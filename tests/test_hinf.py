"""Tests of aeropend_control.hinf against Breganon et al. (2021), Sec. 2-4.

Run: ``make setup`` (the tests import the installed copy), then
``.venv/bin/python -m pytest tests/test_hinf.py -q``.
Every expected number comes either from the paper or from an independent computation
in this file; nothing the module computes is hard-coded into it.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal
import slycot
from slycot.exceptions import SlycotArithmeticError

from aeropend_control import hinf
from aeropend_plant.rig import load_rig

# Rig breganon2021 (Sec. 2.1); J from eq. 2.5, computed here (inertia_breganon lives elsewhere).
M1, M2, L1, L2, MC, R1, R2 = 0.02, 0.295, 0.1465, 0.306, 0.045, 0.02, 0.004
J = (1.0 / 3.0) * M1 * (2 * L1) ** 2 + M2 * L2**2 + 0.5 * MC * (R1**2 + R2**2)
B = 0.0086
W = np.logspace(-2, 3, 500)  # rad/s, the band of the Bode comparison


def _freq(sys, w=W):
    return np.asarray(sys(1j * w))


@pytest.fixture(scope='module')
def designs():
    return {name: hinf.design(name, J, B) for name in hinf.DESIGN_NAMES}


@pytest.fixture(scope='module')
def steps(designs):
    return {name: hinf.linear_step(d, J, B) for name, d in designs.items()}


# ----------------------------------------------------------------- model (Sec. 2)
def test_plant_matches_eq_2_15():
    assert J == pytest.approx(0.0282, abs=5e-5)  # eq. 2.4 text: J = 0.0282
    g = hinf.nominal_plant(J, B)
    num, den = np.ravel(g.num[0][0]), np.ravel(g.den[0][0])
    gain = num[-1] / den[0]
    assert gain == pytest.approx(35.46, rel=1e-3)  # eq. 2.15 numerator
    assert den[1] / den[0] == pytest.approx(0.305, rel=2e-3)  # eq. 2.15 and a1 = 0.3045 (2.13)
    assert den[2] == 0.0  # pure integrator when eps = 0


def test_weights_eq_3_16():
    w1, w2 = hinf.weights()
    assert complex(w1(0)).real == pytest.approx(0.1125 / 0.0025)
    assert complex(w2(0)).real == pytest.approx(5.4 / 50)
    assert abs(complex(w2(1e9j))) == pytest.approx(0.27, rel=1e-6)


def test_augmented_plant_matches_eq_3_17():
    # The augtf realization printed in the paper (4-digit rounding: 8.867 * 0.5 * 8 = 35.468).
    a = [[-0.305, 0, 0, 0], [0.5, 0, 0, 0], [0, -8.867, -0.0025, 0], [0, 0, 0, -50]]
    b = [[0, 8], [0, 0], [1, 0], [0, 1]]
    c = [[0, 0, 0.1125, 0], [0, 0, 0, -8.1], [0, -8.867, 0, 0]]
    d = [[0, 0], [0, 0.27], [1, 0]]
    paper = control.ss(a, b, c, d)
    ours = hinf.augmented_plant(J, B, 0.0)
    assert (ours.ninputs, ours.noutputs) == (2, 3)
    fp, fo = _freq(paper), _freq(ours)
    nz = np.abs(fp) > 0
    assert np.all(np.abs(fo[~nz]) < 1e-12)  # the structural zero (z2 from w)
    assert np.max(np.abs(fo[nz] / fp[nz] - 1)) < 2e-3  # paper rounding is 3.5e-4


def test_slycot_rejects_pure_integrator():
    p = hinf.augmented_plant(J, B, 0.0)
    with pytest.raises(SlycotArithmeticError) as err:
        slycot.sb10fd(p.nstates, 2, 3, 1, 1, 1.0, p.A, p.B, p.C, p.D)
    assert err.value.info == 2  # (A4): rank of [A - jwI, B1; C2, D21] fails at w = 0
    with pytest.raises(ValueError, match='eps'):
        hinf.synthesize(J, B, 'central', eps=0.0)


# ----------------------------------------------------------------- design (Sec. 3)
def test_central_gamma1_reproduces_eq_3_18(designs):
    kp, kc = _freq(designs['published'].ss()), _freq(designs['central'].ss())
    db = np.abs(20 * np.log10(np.abs(kc / kp)))
    phase = np.abs(np.degrees(np.angle(kc / kp)))
    print(
        f'central(gamma=1) vs eq. 3.18: max |dB| = {db.max():.4f}, '
        f'max |dphase| = {phase.max():.3f} deg'
    )
    assert db.max() < 0.5
    assert phase.max() < 2.0
    # The gamma-optimal controller is a different controller (tens of dB apart).
    ko = _freq(designs['optimal'].ss())
    assert np.max(np.abs(20 * np.log10(np.abs(ko / kp)))) > 10.0


def test_gamma_opt_range(designs):
    gam = designs['optimal'].gamma
    print(f'gamma_opt = {gam:.6f}')
    assert 0.04 <= gam <= 0.055


def test_gamma_independent_of_eps():
    opt = [hinf.synthesize(J, B, 'optimal', eps=e) for e in (1e-3, 1e-4, 1e-5)]
    gammas = np.array([d.gamma for d in opt])
    norms = np.array([hinf.mixed_sensitivity_norm(d, J, B) for d in opt])
    print(f'gamma_opt(eps) = {gammas}, true-Gn norms = {norms}')
    assert np.ptp(gammas) <= 1e-4 * gammas.mean()
    assert np.ptp(norms) <= 1e-3 * norms.mean()  # eps = 1e-3 shifts the true-Gn norm by 4e-4
    # The central controller (gamma = 1) is likewise eps-insensitive.
    cen = [
        hinf.mixed_sensitivity_norm(hinf.synthesize(J, B, 'central', eps=e), J, B)
        for e in (1e-3, 1e-4, 1e-5)
    ]
    assert np.ptp(cen) <= 1e-3 * np.mean(cen)


# The rigs whose designs `aeropend design hinf --rig` synthesizes.
RIGS = {
    'breganon2021': (J, B),
    'yamanaka2024': (load_rig('yamanaka2024').J, load_rig('yamanaka2024').b),
}


@pytest.mark.parametrize('eps', [1e-3, 1e-4, 1e-5])
@pytest.mark.parametrize('rig', sorted(RIGS))
def test_every_synthesis_is_clear_of_the_edge(rig, eps):
    """Every design the project synthesizes, at every eps it may use, stabilizes the
    regularized loop with the margin eps / 2, and the S/KS designs leave the mode that
    cancels the regularized plant pole within 2 % of -eps. At gamma_opt itself (what
    'optimal' returned before) that mode came out at +0.53 eps (eps 1e-5) and -0.91 eps
    (1e-4) with OpenBLAS's Haswell kernels, -3.1 and -1.07 eps with Sandybridge's, -1.93
    and -1.11 with Nehalem's, -3.1 and -1.15 with Prescott's: off by 7 % or more on every
    kernel tried. Backed off by OPTIMAL_GAMMA_RTOL it sits at -0.9992 eps (breganon2021)
    and -0.9945 eps (yamanaka2024) on all of them, to 2.4e-4 eps."""
    j, b = RIGS[rig]
    two_block = hinf.augmented_plant(j, b, eps)
    four_block = hinf.disturbance_augmented_plant(j, b, eps)
    opt = hinf.synthesize(j, b, 'optimal', eps=eps)
    loops = {
        'central': (two_block, hinf.synthesize(j, b, 'central', gamma=1.0, eps=eps)),
        'optimal': (two_block, opt),
        'central near gamma_opt': (
            two_block,
            hinf.synthesize(j, b, 'central', gamma=1.02 * opt.gamma, eps=eps),
        ),
        'integral': (four_block, hinf.integral_design(j, b, eps=eps)),
    }
    for name, (plant, design) in loops.items():
        ev = np.linalg.eigvals(plant.lft(design.ss()).A)
        slowest = float(np.max(ev.real))
        print(f'{rig} eps={eps:g} {name}: slowest closed-loop eigenvalue {slowest / eps:+.6f} eps')
        assert slowest < -0.5 * eps, name
        if plant is two_block:
            cancelled = ev[np.argmin(np.abs(ev + eps))]
            assert cancelled.real == pytest.approx(-eps, rel=0.02), name
            assert abs(cancelled.imag) < 1e-3 * eps, name


def test_optimal_is_the_central_controller_just_above_gamma_opt():
    _k, _cl, gamma_opt, _rcond = control.hinfsyn(hinf.augmented_plant(J, B, 1e-4), 1, 1)
    opt = hinf.design('optimal', J, B)
    assert opt.gamma == pytest.approx((1 + hinf.OPTIMAL_GAMMA_RTOL) * gamma_opt, rel=1e-12)
    # It keeps the bound it was computed for, on the true Gn, to the regularization's shift.
    assert hinf.mixed_sensitivity_norm(opt, J, B) == pytest.approx(opt.gamma, rel=1e-4)
    # Its realization no longer carries a pole at about -3e7 rad/s: about -1.37 / rtol.
    fastest = float(np.min(np.linalg.eigvals(opt.A).real))
    assert fastest == pytest.approx(-1.37 / hinf.OPTIMAL_GAMMA_RTOL, rel=0.05)
    with pytest.raises(ValueError, match='rtol'):
        hinf.synthesize(J, B, 'optimal', rtol=0.0)


def test_published_stable_and_norm_below_one(designs):
    k = designs['published']
    cl = hinf.augmented_plant(J, B, 0.0).lft(k.ss())
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    nrm = hinf.mixed_sensitivity_norm(k, J, B)
    # Independent check: a dense frequency sweep is a lower bound close to the peak.
    wg = np.logspace(-5, 5, 20001)
    sweep = np.max(np.linalg.norm(np.asarray(cl(1j * wg)).reshape(2, -1), axis=0))
    print(f'||[W1 S; W2 K S]||_inf on true Gn: published = {nrm:.6f} (sweep {sweep:.6f})')
    assert nrm < 1.0
    assert sweep <= nrm * (1 + 1e-8)
    assert sweep >= nrm * (1 - 1e-3)


def test_norms_of_synthesized_designs(designs):
    n = {name: hinf.mixed_sensitivity_norm(d, J, B) for name, d in designs.items()}
    print('true-Gn norms:', {k: round(v, 6) for k, v in n.items()})
    assert n['central'] <= designs['central'].gamma  # the sb10fd bound gamma = 1 holds
    assert n['optimal'] == pytest.approx(designs['optimal'].gamma, rel=5e-3)
    assert n['optimal'] < n['central'] < n['published'] < 1.0


def test_gamma_too_small_raises_runtime_error(designs):
    gam = designs['optimal'].gamma
    # sb10fd itself fails (Riccati) well below gamma_opt: message from slycot is passed on.
    with pytest.raises(RuntimeError, match='sb10fd failed.*info='):
        hinf.synthesize(J, B, 'central', gamma=0.3 * gam)
    # Just below gamma_opt sb10fd returns a non-stabilizing K without error: caught here.
    with pytest.raises(RuntimeError, match='does not stabilize'):
        hinf.synthesize(J, B, 'central', gamma=0.9 * gam)
    ok = hinf.synthesize(J, B, 'central', gamma=1.02 * gam)
    assert hinf.mixed_sensitivity_norm(ok, J, B) < 1.02 * gam * (1 + 1e-3)


# ----------------------------------------------------------------- time response (Sec. 4)
def test_published_step_against_paper(steps):
    r = steps['published']
    print(
        f'published pi-step: peak {r["peak"]:.4f} rad, overshoot {r["overshoot_percent"]:.3f} %, '
        f'|u|max {r["u_peak"]:.4f} N m'
    )
    # Paper (Sec. 4): "about 3.386 rad", 7.78 % (nonlinear simulation, rounded figures).
    assert r['peak'] == pytest.approx(3.386, abs=0.02)
    assert r['overshoot_percent'] == pytest.approx(7.78, abs=0.5)
    assert r['theta'][-1] == pytest.approx(np.pi, abs=0.01)


def test_optimal_faster_with_larger_control(steps):
    for name, r in steps.items():
        print(
            f'{name}: peak {r["peak"]:.4f}, OS {r["overshoot_percent"]:.3f} %, '
            f'|u|max {r["u_peak"]:.4f}'
        )
    ratio = steps['optimal']['u_peak'] / steps['published']['u_peak']
    print(f'control peak ratio optimal/published = {ratio:.3f}')
    assert 1.8 <= steps['optimal']['overshoot_percent'] <= 2.6  # "about 2 %"
    assert 2.5 <= ratio <= 2.9  # "about 2.7x"
    # The central controller behaves like the published one (same controller up to rounding).
    assert steps['central']['overshoot_percent'] == pytest.approx(
        steps['published']['overshoot_percent'], abs=0.5
    )


# ----------------------------------------------------------------- discrete
def test_discrete_controller_matches_dlsim(designs):
    ad, bd, cd, dd = hinf.discretize(designs['published'], 1e-3, 'tustin')
    for m in (ad, bd, cd, dd):
        assert m.dtype == np.float64
    zmax = np.max(np.abs(np.linalg.eigvals(ad)))
    print(f'max |z| at 1 kHz Tustin = {zmax:.7f}')
    assert 1e-6 < 1 - zmax < 1e-5  # exp(-0.0026 * 1e-3): float64 needed
    e = np.random.default_rng(0).standard_normal(3000)
    ctrl = hinf.DiscreteController(ad, bd, cd, dd)
    u = np.array([ctrl.step(x) for x in e])
    _, y_ref, x_ref = scipy.signal.dlsim((ad, bd, cd, dd, 1e-3), e)
    np.testing.assert_allclose(u, y_ref[:, 0], rtol=0, atol=1e-12)
    # state after N steps equals dlsim's x_N = Ad x_{N-1} + Bd e_{N-1}
    np.testing.assert_allclose(ctrl.state, ad @ x_ref[-1] + bd[:, 0] * e[-1], rtol=0, atol=1e-12)
    ctrl.reset()
    assert np.all(ctrl.state == 0.0)
    assert ctrl.step(1.0) == pytest.approx(float(dd[0, 0]))


@pytest.mark.parametrize('dt', [1e-3, 4e-3])
def test_discretize_is_control_sample_system_bit_for_bit(designs, dt):
    """discretize computes Tustin and ZOH with scipy.linalg alone (issue 26: importing
    python-control was most of a hinf node's start-up): the same floats, bit for bit, as
    control.sample_system, for every design, prefilter and method."""
    filters = [d.prefilter for d in designs.values() if d.prefilter is not None]
    assert filters  # (the integral design's)
    for design in list(designs.values()) + filters:
        for method in hinf.DISCRETIZATION_METHODS:
            ref = control.sample_system(design.ss(), dt, method=method)
            # strict: discretize returns its four matrices, A, B, C and D, as ref has them
            for got, want in zip(
                hinf.discretize(design, dt, method), (ref.A, ref.B, ref.C, ref.D), strict=True
            ):
                want = np.asarray(want, dtype=np.float64)
                assert got.shape == want.shape and got.tobytes() == want.tobytes(), (
                    design.name,
                    method,
                )


def test_the_published_design_needs_neither_python_control_nor_slycot():
    """A hinf node with the published K imports neither (nor scipy.signal, which loads
    scipy.stats and scipy.ndimage): the node's module, the rig, the design, Tustin and
    ZOH."""
    import subprocess
    import sys

    code = (
        'import sys\n'
        'import aeropend_control.nodes.hinf_node\n'
        'from aeropend_control import hinf\n'
        'from aeropend_plant.rig import load_rig\n'
        "r = load_rig('breganon2021')\n"
        "for m in ('tustin', 'zoh'):\n"
        "    hinf.FeedbackLinearizedHinf(hinf.design('published', r.J, r.b), r.k_g, 1e-3, m)\n"
        "print(sorted(m for m in ('control', 'slycot', 'scipy.signal') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == '[]'


def test_discretization_overshoot_deltas(designs, steps):
    k = designs['published']
    os_c = steps['published']['overshoot_percent']
    d_1k = hinf.linear_step(k, J, B, dt=1e-3, method='tustin')['overshoot_percent'] - os_c
    d_100t = hinf.linear_step(k, J, B, dt=1e-2, method='tustin')['overshoot_percent'] - os_c
    d_100z = hinf.linear_step(k, J, B, dt=1e-2, method='zoh')['overshoot_percent'] - os_c
    print(
        f'overshoot deltas (pp): 1 kHz Tustin {d_1k:.4f}, 100 Hz Tustin {d_100t:.4f}, '
        f'100 Hz ZOH {d_100z:.4f}'
    )
    assert abs(d_1k) < 0.1
    assert 0.8 <= d_100z <= 1.3  # "about 1 %"
    # The shift is the sampled loop's delay: dt/2 (plant ZOH) with Tustin, dt with a ZOH K too.
    assert 9.0 <= d_100t / d_1k <= 11.0
    assert 1.8 <= d_100z / d_100t <= 2.2
    g, kc = hinf.nominal_plant(J, B), k.ss()
    t = np.linspace(0, 10, 20001)
    num, den = control.pade(0.5e-3, 3)
    y = control.forced_response(
        control.feedback(g * kc * control.tf(num, den), 1), t, np.pi
    ).outputs
    d_delay = 100 * (np.max(y) / np.pi - 1) - os_c
    assert d_1k == pytest.approx(d_delay, rel=0.05)


# ----------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    'kwargs',
    [
        dict(method='mu'),
        dict(J=0.0),
        dict(J=-0.03),
        dict(J=math.nan),
        dict(b=0.0),
        dict(b=math.nan),
        dict(gamma=0.0),
        dict(gamma=-1.0),
        dict(gamma=math.nan),
        dict(eps=-1e-4),
        dict(eps=math.inf),
    ],
)
def test_synthesize_bad_inputs(kwargs):
    args = dict(J=J, b=B, method='central', gamma=1.0, eps=1e-4) | kwargs
    with pytest.raises(ValueError):
        hinf.synthesize(**args)


def test_other_bad_inputs(designs):
    with pytest.raises(ValueError):
        hinf.design('lqr', J, B)
    with pytest.raises(ValueError):
        hinf.nominal_plant(math.nan, B)
    with pytest.raises(ValueError):
        hinf.discretize(designs['published'], 0.0)
    with pytest.raises(ValueError):
        hinf.discretize(designs['published'], 1e-3, 'magic')
    with pytest.raises(ValueError):
        hinf.linear_step(designs['published'], J, B, dt=-1e-3)
    ctrl = hinf.DiscreteController(*hinf.discretize(designs['published'], 1e-3))
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError):
            ctrl.step(bad)
    with pytest.raises(ValueError):
        hinf.DiscreteController(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.zeros((1, 1)))


def _settling_with_motors_off(
    off_s: float, anti_windup: bool, dt: float = 1 / 250, t_final: float = 12.0
) -> float:
    """The sampled linear loop (exact feedback linearization, as ``linear_step``) with
    the π step at t = 0 and the motors off for ``off_s``: the controller runs on, its
    commands are not applied (a watchdog holds the motor off). Conditional integration
    as the node does it: limited once three samples in a row fell short by > 0.01 N m.
    Returns the last time the rod is outside 0.05 rad of π (t_final if it never gets in).
    """
    g = control.sample_system(control.ss(hinf.nominal_plant(J, B, 0.0)), dt, 'zoh')
    ap, bp, cp = (np.array(m, dtype=np.float64) for m in (g.A, g.B, g.C))
    ctrl = hinf.DiscreteController(*hinf.discretize(hinf.published_design(), dt))
    x = np.zeros(ap.shape[0])
    run = limited = 0
    outside = 0.0
    for k in range(int(round(t_final / dt))):
        theta = float(cp[0] @ x)
        if abs(theta - math.pi) > 0.05:
            outside = (k + 1) * dt
        u = ctrl.step(math.pi - theta, limited if anti_windup else 0)
        applied = 0.0 if k * dt < off_s else u
        run = run + 1 if u - applied > 0.01 else 0
        limited = 1 if run >= 3 else 0
        x = ap @ x + bp[:, 0] * applied
    return outside


def test_motors_off_at_the_step_wind_up_the_published_k_unless_conditioned():
    # Half a second with the motors off at the step (a by-hand motor that matched its
    # controller late): the published K's slow mode winds up and the rod is still not
    # within 0.05 rad of π 12 s later; conditioned, the response is the nominal one
    # delayed by the half second (2.74 s nominal settling + 0.5 s, within a sample or two).
    nominal = _settling_with_motors_off(0.0, anti_windup=False)
    assert nominal == pytest.approx(2.74, abs=0.02)
    assert _settling_with_motors_off(0.0, anti_windup=True) == nominal
    assert _settling_with_motors_off(0.5, anti_windup=False) >= 12.0
    assert _settling_with_motors_off(0.5, anti_windup=True) == pytest.approx(
        nominal + 0.5, abs=0.05
    )


def test_feedback_linearized_hinf_is_eq_2_2_around_k_and_its_prefilter():
    """What the hinf node runs each sample: τ = k_g sin θ + K(F r − θ), F at rest at its
    first reference, the anti-windup flag passed to K, k_g changed at runtime (the node's
    ``feedback_linearization``), bit for bit against K and F run by hand; ``track`` makes
    K's next output the applied torque less k_g sin θ; ``reset`` starts both over."""
    design, dt, k_g = hinf.integral_design(J, B), 1e-3, 0.93799
    loop = hinf.FeedbackLinearizedHinf(design, k_g, dt)
    K = hinf.DiscreteController(*hinf.discretize(design, dt))
    F = hinf.DiscreteController(*hinf.discretize(design.prefilter, dt))
    F.settle(0.5)
    rng = np.random.default_rng(3)
    for k in range(400):
        if k == 200:
            loop.k_g = k_g = 0.0
        theta, r = float(rng.uniform(-3.0, 3.0)), 0.5 if k < 100 else 2.0
        limited = int(rng.integers(-1, 2))
        expected = k_g * math.sin(theta) + K.step(F.step(r) - theta, limited)
        assert loop.command(theta, r, limited) == expected
        assert loop.step(theta, None, r)[1] == 0
        K.step(F.step(r) - theta)
    # track, on the published K (no prefilter: the next error is the last one exactly)
    k_g = 0.93799
    loop = hinf.FeedbackLinearizedHinf(hinf.published_design(), k_g, dt)
    for k in range(50):
        loop.command(0.01 * k, 1.0)
    loop.track(0.25, 0.49)
    assert loop.K.step(1.0 - 0.49) == pytest.approx(0.25 - k_g * math.sin(0.49), abs=1e-12)
    loop.reset()
    fresh = hinf.FeedbackLinearizedHinf(hinf.published_design(), k_g, dt)
    assert [loop.command(0.1 * k, 1.0) for k in range(5)] == [
        fresh.command(0.1 * k, 1.0) for k in range(5)
    ]
