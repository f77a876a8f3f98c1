"""Robust integral switched control via LMIs of Yamanaka et al. (2024), Sec. 2-4.

ROS-free: imports numpy, cvxpy (Clarabel, SCS as fallback) and the plant package.

Model (eq. 1-6)
---------------
Eq. 1 is ``I θ'' = g(−m1 L1 + m2 L2) sin θ − b θ' + τ``, i.e. the rig module's
``J θ'' = −k_g sin θ − b θ' + τ`` with J = I and k_g = (m1 L1 − m2 L2) g. Linearized at
(θ, θ', τ) = (θ0, 0, u0) (eq. 2-3), with x1 = θ − θ0, x2 = θ', u = τ − u0, and augmented
with the integral state ξ (eq. 5-6)::

    d/dt [x1, x2, ξ] = [[0, 1, 0], [a21, a22, 0], [1, 0, 0]] [x1, x2, ξ] + [0, b2, 0] u − [0, 0, r0]

    a21 = (g/I)(−m1 L1 + m2 L2) cos θ0 = −(k_g/J) cos θ0,  a22 = −b/J,  b2 = 1/J.

How the reference enters: eq. 5 writes ξ' = C x − r0 with C x = x1 = θ − θ0, so ξ' is the
tracking error θ − r only if r0 = r − θ0, the reference *measured from the operating
point*. Feeding the absolute angle r as r0 makes the integrator settle at x1 = r, i.e.
θ = r + θ0 (with θ0 = 0.5236 rad, 30° too high). :class:`SwitchedController` takes the
absolute r and forms r0 = r − θ0 itself.

Polytope (eq. 7-8)
------------------
Three elements of eq. 6 are uncertain (s = 3, N = 2^3 = 8): a21, a22 and b2, each
bounded independently (an over-bounding box; I enters all three). Vertex order of eq. 8,
i = 1 … 8 with i − 1 = 4 s21 + 2 s22 + sb:

* s21 = 0: a21 at its upper end (−9.6341), 1: lower end (−31.0361)  → A1=A2, …, A7=A8
* s22 = 0: a22 upper end (−1.2347), 1: lower end (−1.8444)
* sb  = 0: b2 lower end (139.9890, odd vertices), 1: upper end (171.0977, even vertices)

Two readings of the parameter uncertainty (see :func:`explain_printed_vertices`):

* :func:`vertices_from_intervals` — the intervals printed above eq. 7 (the rig file's
  ``*_range``). 1/I ∈ [1/0.0071, 1/0.0058] = [140.845, 172.414]: *not* what eq. 8 prints.
* :func:`vertices_paper_reading` — ±10 % around every parameter, with an unrounded
  inertia I ≈ 0.006494 kg m² (Table 1 rounds it to 0.0065). I is *derived* from the
  printed b2 values: 1/(1.1 I) = 139.9890 and 1/(0.9 I) = 171.0977 give the same I to
  2e-7 relative, which confirms the ±10 % reading; with it a22 = −0.9 b/(1.1 I) = −1.2347
  and −1.1 b/(0.9 I) = −1.8444 are reproduced to all printed digits. This is the reading
  the paper used. The printed a21 extremes are reproduced by no reading exactly: ±10 % on
  L1, L2, m1, m2 and on the *rounded* I = 0.0065 gives −31.0310 / −9.6309 (0.016 % /
  0.033 % off), the unrounded I gives −31.0596 / −9.6398, the interval box gives
  −31.3009 / −9.7251 (0.9 % off). So the paper's a21 comes from the ±10 % reading with
  inputs we do not have to full precision; ``vertices_paper_reading`` uses the rounded I
  for a21 (the closer one; ``a21_inertia='unrounded'`` switches).

LMIs (Theorems 1-2, eq. 10-11)
------------------------------
With X = Xᵀ > 0 and M_i (1×3): for every i,
``X A_iᵀ + A_i X − B_i M_i − M_iᵀ B_iᵀ + 2βX < 0`` and for i < j
``(A_i + A_j)X + X(A_i + A_j)ᵀ − B_i M_j − B_j M_i − M_iᵀ B_jᵀ − M_jᵀ B_iᵀ + 4βX ≤ 0``;
Theorem 2 adds ``[[η_x I, I], [I, X]] > 0`` and ``[[η I, M_iᵀ], [M_i, 1]] > 0``. Strict
inequalities are imposed with a margin (``≤ −margin·I`` / ``≥ margin·I``, default 1e-6);
the i < j conditions are non-strict as printed. K_i = M_i X⁻¹, P = X⁻¹. A pure
feasibility problem (no objective), as in the paper (YALMIP/SeDuMi); solved with Clarabel,
SCS if Clarabel errors or returns an inaccurate/unknown status. Every returned design is
re-checked numerically; :class:`DesignError` (with ``status``) otherwise.

Switching law (Theorem 3, eq. 12-14)
------------------------------------
B̄(α) = B0 g(α) with B0 = [0, 1, 0]ᵀ and g(α) = 1/I > 0 (eq. 13), so the unknown B̄(α) in
eq. 12 can be replaced by the constant B0 (eq. 14)::

    σ = argmin*_i f_i(x̂),   f_i(x̂) = −x̂ᵀ P B0 K_i x̂,   u = u0 − K_σ x̂,

argmin* the smallest index among the minimizers. σ is reported 1-based, as in the paper's
figures. u0 (eq. 16) = −g(−m1 L1 + m2 L2) sin θ0 = k_g sin θ0 = 0.0716 N m nominal.

Published gains (eq. 15) — see :func:`check_published_gains`. With the B ordering printed
in eq. 8 the diagonal closed loops A1 − B1K1, A5 − B5K5, A7 − B7K7 have eigenvalues
slower than −β = −2, so eq. 10 cannot hold at β = 2 for any X; with the B values of odd
and even vertices swapped they are feasible. The function computes this; nothing here
asserts it. The paper prints no P, which eq. 14 needs: :func:`published_design` takes
the X that Clarabel returns for eq. 10-11 with the eq. 15 gains fixed (β = 2, η = 11,
η_x = 13, B-swapped order). Any certificate is valid, but the tracking details depend on
it (e.g. the nominal-u0 overshoot after the first step is 0.06-1.6 % over the
certificates tried); the u0min / u0max cases hardly change.

Steady-state switching. Theorem 3 is a regulation result (r0 = 0, equilibrium x̂ = 0).
With r0 ≠ 0 the equilibrium x̂_ss = [r0, 0, ξ_ss] is not 0, the law is evaluated on x̂
itself, and it can keep switching at the equilibrium (a discrete sliding motion between
two gains, torque ripple ≈ |(K_i − K_j) x̂_ss|). ``hysteresis`` in
:class:`SwitchedController` trades that against the decay guarantee.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator, Sequence

import cvxpy as cp
import numpy as np

from aeropend_msgs_util.checks import finite as _finite
from aeropend_msgs_util.checks import positive as _positive

__all__ = [
    'DesignError', 'Polytope', 'SwitchedDesign', 'SwitchedController', 'SimulationResult',
    'PRINTED_A21', 'PRINTED_A22', 'PRINTED_B2', 'U0_MIN', 'U0_MAX', 'B0',
    'augmented_matrices', 'polytope_vertices', 'vertices_from_intervals',
    'vertices_paper_reading', 'vertices_relative', 'printed_vertices', 'swap_b',
    'unrounded_inertia_from_print', 'explain_printed_vertices', 'u0_nominal', 'u0_range',
    'design_switched', 'design_for_rig', 'RIG_THEOREM2_DEFAULTS',
    'closed_loop_eigenvalues', 'spectral_decay_bound',
    'certified_decay_rate', 'fixed_gain_feasible', 'published_gains', 'published_design',
    'check_published_gains', 'switching_functions', 'switching_index', 'reference_eq17',
    'simulate', 'segment_metrics', 'sigma_fractions', 'chattering',
    'hysteresis_decay_bound', 'filtered_derivative',
]

# ----------------------------------------------------------------- printed numbers
#: Eq. 8 as printed: a21 (A1..A4, A5..A8), a22 (A1,A2,A5,A6 / A3,A4,A7,A8), b2 (odd / even).
PRINTED_A21 = (-9.6341, -31.0361)
PRINTED_A22 = (-1.2347, -1.8444)
PRINTED_B2 = (139.9890, 171.0977)
#: Sec. 4: u0 from the extreme parameter values.
U0_MIN, U0_MAX = 0.0397, 0.1047
#: Eq. 13.
B0 = np.array([[0.0], [1.0], [0.0]])

# Eq. 15.
_K_EQ15 = (
    (0.2865, 0.0534, 0.5174), (0.3278, 0.0640, 0.6242),
    (0.2874, 0.0499, 0.5187), (0.3223, 0.0596, 0.6169),
    (0.1466, 0.0518, 0.5010), (0.1968, 0.0648, 0.6332),
    (0.1439, 0.0473, 0.4943), (0.1829, 0.0587, 0.6109),
)

_OK = ('optimal', 'optimal_inaccurate')


class DesignError(RuntimeError):
    """The LMIs are infeasible, or the solver failed. ``status`` holds the solver status."""

    def __init__(self, message: str, status: str | None = None, solver: str | None = None):
        super().__init__(f'{message} (status: {status}, solver: {solver})')
        self.status = status
        self.solver = solver


# ----------------------------------------------------------------- input checks
def _interval(name: str, lo: float, hi: float) -> tuple[float, float]:
    lo, hi = _finite(f'{name} lower', lo), _finite(f'{name} upper', hi)
    if lo > hi:
        raise ValueError(f'{name} interval must have lower <= upper, got [{lo}, {hi}]')
    return lo, hi


# ----------------------------------------------------------------- model (eq. 3, 6)
def augmented_matrices(k_g: float, J: float, b: float, theta0: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 6: (Ā, B̄) of the integral-augmented linearization at θ0.

    x̂ = [θ − θ0, θ', ξ], ξ' = x1 − r0 (r0 = r − θ0, see the module docstring);
    a21 = −(k_g/J) cos θ0 (for the counterweight rig (g/I)(−m1 L1 + m2 L2) cos θ0),
    a22 = −b/J, b2 = 1/J.
    """
    k_g, b, theta0 = _finite('k_g', k_g), _finite('b', b), _finite('theta0', theta0)
    J = _positive('J', J)
    A = np.array([[0.0, 1.0, 0.0],
                  [-(k_g / J) * math.cos(theta0), -b / J, 0.0],
                  [1.0, 0.0, 0.0]])
    B = np.array([[0.0], [1.0 / J], [0.0]])
    return A, B


@dataclass(frozen=True)
class Polytope:
    """Vertices (Ā_i, B̄_i), i = 1..N, of eq. 7-8, in the printed order.

    ``A`` is (N, 3, 3), ``B`` is (N, 3, 1). ``a21``, ``a22``, ``b2`` are the (lower, upper)
    ends used. Iterating yields (A_i, B_i).
    """

    A: np.ndarray
    B: np.ndarray
    a21: tuple[float, float]
    a22: tuple[float, float]
    b2: tuple[float, float]
    reading: str = ''
    theta0: float | None = None

    def __len__(self) -> int:
        return len(self.A)

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        return iter(zip(self.A, self.B))

    @property
    def g_max(self) -> float:
        """max_i g_i with B̄_i = B0 g_i (eq. 13): the largest input gain 1/J."""
        return float(np.max(self.B[:, 1, 0]))


def polytope_vertices(a21: tuple[float, float], a22: tuple[float, float],
                      b2: tuple[float, float], *, reading: str = '',
                      theta0: float | None = None) -> Polytope:
    """The 2^3 vertices from the three (lower, upper) element ranges, eq. 8 order.

    i − 1 = 4 s21 + 2 s22 + sb; s21 = 0 takes a21's upper end, s22 = 0 a22's upper end,
    sb = 0 b2's *lower* end — that is how eq. 8 prints them (A1 = A2 has −9.6341 and
    −1.2347, B odd = 139.9890).
    """
    a21, a22, b2 = _interval('a21', *a21), _interval('a22', *a22), _interval('b2', *b2)
    if not b2[0] > 0.0:
        raise ValueError(f'b2 = 1/J must be > 0 on its whole interval, got {b2}')
    A, B = [], []
    for s21, s22, sb in itertools.product((0, 1), repeat=3):
        A.append([[0.0, 1.0, 0.0], [a21[1 - s21], a22[1 - s22], 0.0], [1.0, 0.0, 0.0]])
        B.append([[0.0], [b2[sb]], [0.0]])
    return Polytope(np.array(A), np.array(B), a21, a22, b2, reading, theta0)


def _counterweight(rig) -> dict:
    if rig.model != 'counterweight':
        raise ValueError(f"rig '{rig.name}' is a {rig.model} rig; this needs the "
                         f"counterweight model (Yamanaka 2024)")
    return rig.params


def _a21_box(L1, L2, m1, m2, I, g, theta0) -> tuple[float, float]:
    """Extremes of (g/I)(−m1 L1 + m2 L2) cos θ0 over a box: monotone in each parameter,
    so the 2^5 corners suffice."""
    vals = [(g / i) * (-a * c + d * bb) * math.cos(theta0)
            for c, bb, a, d, i in itertools.product(L1, L2, m1, m2, I)]
    return min(vals), max(vals)


def vertices_from_intervals(rig, theta0: float | None = None) -> Polytope:
    """Eq. 8 from the intervals printed above eq. 7 (the rig's ``*_range``).

    a21 over the box of L1, L2, m1, m2, I; a22 = −b/I over b, I; b2 = 1/I over I.
    For yamanaka2024: a21 ∈ [−31.3009, −9.7251], a22 ∈ [−1.8621, −1.2394],
    b2 ∈ [140.845, 172.414] — not the printed eq. 8.
    """
    p = _counterweight(rig)
    theta0 = _finite('theta0', p['theta0'] if theta0 is None else theta0)
    I, bint = p['I_range'], p['b_range']
    a21 = _a21_box(p['L1_range'], p['L2_range'], p['m1_range'], p['m2_range'], I, p['g'],
                   theta0)
    a22 = (-bint[1] / I[0], -bint[0] / I[1])
    b2 = (1.0 / I[1], 1.0 / I[0])
    return polytope_vertices(a21, a22, b2, reading='intervals', theta0=theta0)


def unrounded_inertia_from_print(rel: float = 0.10) -> tuple[float, float]:
    """I implied by the printed b2 values under the ±rel reading.

    1/((1 + rel) I) = 139.9890 and 1/((1 − rel) I) = 171.0977 each give an I; returns
    (their mean, relative disagreement). At rel = 0.10 both are 0.00649402 kg m² and agree
    to ~2e-7 (the 4-decimal print), which is what identifies the ±10 % reading.
    """
    rel = _positive('rel', rel)
    if rel >= 1.0:
        raise ValueError(f'rel must be < 1, got {rel}')
    i_lo = 1.0 / ((1.0 + rel) * PRINTED_B2[0])
    i_hi = 1.0 / ((1.0 - rel) * PRINTED_B2[1])
    return 0.5 * (i_lo + i_hi), abs(i_lo - i_hi) / (0.5 * (i_lo + i_hi))


def vertices_paper_reading(rig, rel: float = 0.10, I_unrounded: float | None = None, *,
                           a21_inertia: str = 'nominal',
                           theta0: float | None = None) -> Polytope:
    """Eq. 8 as the paper computed it: every parameter ±rel around its nominal value.

    ``I_unrounded`` defaults to :func:`unrounded_inertia_from_print` (≈ 0.006494). a22 and
    b2 use it: b2 = 1/((1 ± rel) I_u), a22 = −(1 ∓ rel) b/((1 ± rel) I_u). a21 takes the
    ±rel box over L1, L2, m1, m2 and I, with I the rig's rounded nominal value
    (``a21_inertia='nominal'``, closest to the print) or I_u (``'unrounded'``).
    """
    p = _counterweight(rig)
    rel = _positive('rel', rel)
    if rel >= 1.0:
        raise ValueError(f'rel must be < 1, got {rel}')
    if I_unrounded is None:
        I_unrounded = unrounded_inertia_from_print(rel)[0]
    Iu = _positive('I_unrounded', I_unrounded)
    if a21_inertia not in ('nominal', 'unrounded'):
        raise ValueError(f"a21_inertia must be 'nominal' or 'unrounded', got {a21_inertia!r}")
    theta0 = _finite('theta0', p['theta0'] if theta0 is None else theta0)

    def box(v):
        return (v * (1.0 - rel), v * (1.0 + rel))

    I_a21 = p['I'] if a21_inertia == 'nominal' else Iu
    a21 = _a21_box(box(p['L1']), box(p['L2']), box(p['m1']), box(p['m2']), box(I_a21),
                   p['g'], theta0)
    b = p['b']
    a22 = (-(1.0 + rel) * b / ((1.0 - rel) * Iu), -(1.0 - rel) * b / ((1.0 + rel) * Iu))
    b2 = (1.0 / ((1.0 + rel) * Iu), 1.0 / ((1.0 - rel) * Iu))
    return polytope_vertices(a21, a22, b2, reading=f'paper(rel={rel}, a21 I={a21_inertia})',
                             theta0=theta0)


def vertices_relative(k_g: float, J: float, b: float, theta0: float,
                      rel: float = 0.10) -> Polytope:
    """Eq. 8 for a generic rig: J, k_g, b each ±rel around nominal, linearized at θ0."""
    k_g, b, theta0 = _finite('k_g', k_g), _finite('b', b), _finite('theta0', theta0)
    J, rel = _positive('J', J), _positive('rel', rel)
    if rel >= 1.0:
        raise ValueError(f'rel must be < 1, got {rel}')
    Js = (J * (1 - rel), J * (1 + rel))
    vals = [-(k * math.cos(theta0)) / j for k in (k_g * (1 - rel), k_g * (1 + rel)) for j in Js]
    bs = (b * (1 - rel), b * (1 + rel))
    a22 = (-bs[1] / Js[0], -bs[0] / Js[1])
    b2 = (1.0 / Js[1], 1.0 / Js[0])
    return polytope_vertices((min(vals), max(vals)), a22, b2,
                             reading=f'relative(rel={rel})', theta0=theta0)


def printed_vertices() -> Polytope:
    """Eq. 8 exactly as printed (4 decimals)."""
    return polytope_vertices((PRINTED_A21[1], PRINTED_A21[0]), (PRINTED_A22[1], PRINTED_A22[0]),
                             PRINTED_B2, reading='printed', theta0=0.5236)


def swap_b(vertices: Polytope) -> Polytope:
    """The same polytope with the B̄ of odd and even vertices exchanged (B1 ↔ B2, …)."""
    B = vertices.B.reshape(-1, 2, 3, 1)[:, ::-1].reshape(vertices.B.shape)
    return Polytope(vertices.A.copy(), B.copy(), vertices.a21, vertices.a22,
                    vertices.b2[::-1], vertices.reading + '+b_swapped', vertices.theta0)


def u0_nominal(k_g: float, theta0: float) -> float:
    """Eq. 16: u0 = −g(−m1 L1 + m2 L2) sin θ0 = k_g sin θ0 (the equilibrium torque)."""
    return _finite('k_g', k_g) * math.sin(_finite('theta0', theta0))


def u0_range(rig, reading: str = 'intervals', rel: float = 0.10,
             g: float | None = None) -> tuple[float, float]:
    """Extremes of eq. 16 over the uncertain L1, L2, m1, m2 (I does not enter).

    ``reading='intervals'``: the printed box → (0.03987, 0.10482); ``'paper'``: ±rel →
    (0.03976, 0.10481). The printed 0.0397 / 0.1047 match neither when rounded; they do
    match ±10 % with g = 9.8 (0.03972, 0.10470) — pass ``g`` to try.
    """
    p = _counterweight(rig)
    g = p['g'] if g is None else _positive('g', g)
    if reading == 'intervals':
        boxes = [p[f'{k}_range'] for k in ('L1', 'L2', 'm1', 'm2')]
    elif reading == 'paper':
        boxes = [(p[k] * (1 - rel), p[k] * (1 + rel)) for k in ('L1', 'L2', 'm1', 'm2')]
    else:
        raise ValueError(f"reading must be 'intervals' or 'paper', got {reading!r}")
    s = math.sin(p['theta0'])
    vals = [g * (a * c - d * bb) * s for c, bb, a, d in itertools.product(*boxes)]
    return min(vals), max(vals)


def explain_printed_vertices(rig) -> dict:
    """Which reading reproduces the printed eq. 8 numbers (report dict; nothing asserted).

    For each reading: the a21, a22, b2 ends, and the largest absolute and relative error
    against the print per element.
    """
    Iu, disagreement = unrounded_inertia_from_print()
    readings = {
        'intervals': vertices_from_intervals(rig),
        'paper': vertices_paper_reading(rig),
        'paper_a21_unrounded_I': vertices_paper_reading(rig, a21_inertia='unrounded'),
    }
    printed = printed_vertices()
    out: dict = {'I_unrounded': Iu, 'I_unrounded_disagreement': disagreement, 'readings': {}}
    for name, poly in readings.items():
        entry = {}
        for key in ('a21', 'a22', 'b2'):
            got, ref = np.array(getattr(poly, key)), np.array(getattr(printed, key))
            entry[key] = tuple(float(v) for v in got)
            entry[f'{key}_abs_err'] = float(np.max(np.abs(got - ref)))
            entry[f'{key}_rel_err'] = float(np.max(np.abs(got - ref) / np.abs(ref)))
        out['readings'][name] = entry
    out['u0_range'] = {'intervals': u0_range(rig, 'intervals'), 'paper': u0_range(rig, 'paper'),
                       'paper_g9.8': u0_range(rig, 'paper', g=9.8),
                       'printed': (U0_MIN, U0_MAX)}
    return out


# ----------------------------------------------------------------- vertices/gain checks
def _as_vertices(vertices) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(vertices, Polytope):
        A, B = vertices.A, vertices.B
    else:
        pairs = list(vertices)
        if not pairs:
            raise ValueError('need at least one vertex')
        A = np.array([np.asarray(a, dtype=float) for a, _ in pairs])
        B = np.array([np.asarray(b, dtype=float).reshape(-1, 1) for _, b in pairs])
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    if A.ndim != 3 or A.shape[1] != A.shape[2] or B.ndim != 3 or B.shape[:2] != A.shape[:2]:
        raise ValueError(f'vertices must be N square A_i and N column B_i, got A {A.shape}, '
                         f'B {B.shape}')
    if B.shape[2] != 1:
        raise ValueError('only single-input vertices (B_i is n x 1) are supported')
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ValueError('vertices must be finite')
    return A, B


def _as_gains(gains, N: int, n: int) -> np.ndarray:
    K = np.asarray(gains, dtype=float)
    if K.ndim == 3 and K.shape[1] == 1:
        K = K[:, 0, :]
    if K.shape != (N, n):
        raise ValueError(f'gains must be {N} x {n} (one row per vertex), got {K.shape}')
    if not np.all(np.isfinite(K)):
        raise ValueError('gains must be finite')
    return K


def _as_P(P, n: int) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    if P.shape != (n, n) or not np.all(np.isfinite(P)):
        raise ValueError(f'P must be a finite {n} x {n} matrix, got shape {P.shape}')
    if not np.allclose(P, P.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(P).max())):
        raise ValueError('P must be symmetric')
    P = 0.5 * (P + P.T)
    if np.linalg.eigvalsh(P).min() <= 0.0:
        raise ValueError('P must be positive definite')
    return P


def closed_loop_eigenvalues(vertices, gains) -> np.ndarray:
    """eig(A_i − B_i K_j) for every vertex i and gain j: complex array (N, N, n)."""
    A, B = _as_vertices(vertices)
    K = _as_gains(gains, len(A), A.shape[1])
    return np.array([[np.linalg.eigvals(A[i] - B[i] @ K[j:j + 1]) for j in range(len(K))]
                     for i in range(len(A))])


def _closed_loops(A, B, K):
    N = len(A)
    diag = [A[i] - B[i] @ K[i:i + 1] for i in range(N)]
    cross = {(i, j): A[i] - B[i] @ K[j:j + 1] + A[j] - B[j] @ K[i:i + 1]
             for i in range(N) for j in range(i + 1, N)}
    return diag, cross


def spectral_decay_bound(vertices, gains) -> dict:
    """Necessary conditions of eq. 10 with K fixed: eq. 10 (i) needs every eigenvalue of
    A_i − B_i K_i left of −β, eq. 10 (i<j) those of (G_ij + G_ji)/2. Returns the
    per-vertex spectral abscissas and ``bound`` = the largest β these allow."""
    A, B = _as_vertices(vertices)
    K = _as_gains(gains, len(A), A.shape[1])
    diag, cross = _closed_loops(A, B, K)
    d = np.array([np.linalg.eigvals(G).real.max() for G in diag])
    c = {k: float(np.linalg.eigvals(H / 2).real.max()) for k, H in cross.items()}
    worst_c = max(c.values()) if c else -math.inf
    return {'diag_abscissa': d, 'cross_abscissa': c, 'cross_abscissa_max': worst_c,
            'bound': float(-max(d.max(), worst_c))}


# ----------------------------------------------------------------- LMI solving
def _solve(problem: cp.Problem, solver: str, fallback: str | None
           ) -> tuple[str, str, float, str]:
    """Solve with ``solver``, then ``fallback`` if it errors or is not conclusive
    (status other than optimal / infeasible / unbounded).

    Returns (status, solver used, solver time in s, detail); status 'solver_error' when
    the solver raised (detail holds its message)."""
    tried: list[tuple[str, str, str]] = []
    for name in [solver] + ([fallback] if fallback and fallback != solver else []):
        try:
            if name == 'SCS':
                problem.solve(solver=name, eps_abs=1e-9, eps_rel=1e-9, max_iters=200000)
            else:
                problem.solve(solver=name)
        except cp.error.SolverError as exc:
            tried.append((name, 'solver_error', str(exc)))
            continue
        status = problem.status
        stats = problem.solver_stats
        t = float(stats.solve_time) if stats is not None and stats.solve_time is not None \
            else math.nan
        if status in ('optimal', 'infeasible', 'unbounded'):
            return status, name, t, ''
        tried.append((name, str(status), ''))
    name, status, detail = tried[-1] if tried else (solver, 'not_run', '')
    return status, name, math.nan, '; '.join(f'{n}: {s} {d}'.strip() for n, s, d in tried)


def _sym(E):
    return 0.5 * (E + E.T)


@dataclass(frozen=True)
class SwitchedDesign:
    """Result of Theorems 1-2: K_i = M_i X⁻¹ (rows of ``gains``), P = X⁻¹.

    ``solve_time_s`` is the solver's own time (cvxpy ``solver_stats.solve_time``),
    ``setup_time_s`` everything else of the call: building the cvxpy problem,
    canonicalization and the solver interface.
    """

    vertices: Polytope
    gains: np.ndarray
    P: np.ndarray
    beta: float
    eta: float | None
    eta_x: float | None
    solver: str
    solve_time_s: float
    setup_time_s: float
    status: str = 'optimal'
    theta0: float | None = None
    u0: float | None = None
    X: np.ndarray | None = field(default=None, repr=False)


def design_switched(vertices, beta: float = 2.0, eta: float | None = 11.0,
                    eta_x: float | None = 13.0, *, margin: float = 1e-6,
                    solver: str = 'CLARABEL', fallback: str | None = 'SCS',
                    theta0: float | None = None, u0: float | None = None) -> SwitchedDesign:
    """Solve the LMIs of Theorem 1 (eq. 10, i and i < j) and Theorem 2 (eq. 11).

    ``eta = eta_x = None`` drops Theorem 2; the problem is then homogeneous in (X, M) and
    is normalized by X ≥ I. Raises :class:`DesignError` when infeasible or unsolved.
    """
    t_start = time.perf_counter()
    A, B = _as_vertices(vertices)
    if not isinstance(vertices, Polytope):
        vertices = Polytope(A, B, (math.nan,) * 2, (math.nan,) * 2, (math.nan,) * 2, 'given')
    beta = _finite('beta', beta)
    if beta < 0.0:
        raise ValueError(f'beta must be >= 0, got {beta}')
    if (eta is None) != (eta_x is None):
        raise ValueError('give both eta and eta_x (Theorem 2) or neither')
    if eta is not None:
        eta, eta_x = _positive('eta', eta), _positive('eta_x', eta_x)
    margin = _finite('margin', margin)
    if margin < 0.0:
        raise ValueError(f'margin must be >= 0, got {margin}')
    N, n = A.shape[0], A.shape[1]
    m = B.shape[2]

    X = cp.Variable((n, n), symmetric=True)
    M = [cp.Variable((m, n)) for _ in range(N)]
    problem = cp.Problem(cp.Minimize(0),
                         _theorem_constraints(A, B, X, M, beta, eta, eta_x, margin))
    status, used, t_solve, detail = _solve(problem, solver, fallback)
    total = time.perf_counter() - t_start
    if status not in _OK:
        raise DesignError(f'Theorem 1-2 LMIs not solved at beta={beta}, eta={eta}, '
                          f'eta_x={eta_x}' + (f' [{detail}]' if detail else ''), status, used)
    Xv = _sym(np.asarray(X.value))
    Mv = np.array([np.asarray(Mi.value).reshape(m, n) for Mi in M])
    if np.linalg.eigvalsh(Xv).min() <= 0.0:
        raise DesignError('solver returned X that is not positive definite',
                          'verification_failed', used)
    P = np.linalg.inv(Xv)
    P = 0.5 * (P + P.T)
    K = np.array([Mv[i] @ P for i in range(N)]).reshape(N, n)
    # Independent numerical re-check of what the solver claims (eq. 10, 11).
    tol = 1e-7 * max(1.0, float(np.abs(A).max()), float(np.abs(B).max()))
    for i in range(N):
        L = A[i] @ Xv - B[i] @ Mv[i]
        if np.linalg.eigvalsh(L + L.T + 2 * beta * Xv).max() >= tol:
            raise DesignError(f'eq. 10 (i={i + 1}) violated by the returned solution',
                              'verification_failed', used)
    for i in range(N):
        for j in range(i + 1, N):
            L = (A[i] + A[j]) @ Xv - B[i] @ Mv[j] - B[j] @ Mv[i]
            if np.linalg.eigvalsh(L + L.T + 4 * beta * Xv).max() > tol:
                raise DesignError(f'eq. 10 (i={i + 1}<j={j + 1}) violated by the returned '
                                  f'solution', 'verification_failed', used)
    return SwitchedDesign(vertices=vertices, gains=K, P=P, beta=beta, eta=eta, eta_x=eta_x,
                          solver=used, solve_time_s=t_solve,
                          setup_time_s=total - (t_solve if math.isfinite(t_solve) else 0.0),
                          status=status, theta0=theta0 if theta0 is not None
                          else vertices.theta0, u0=u0, X=Xv)


#: Theorem 2 defaults per rig model: the paper's (η, η_x) for the counterweight rig. For
#: breganon2021 (b2 = 1/J ≈ 35, about 4.3x smaller than Yamanaka's ≈ 154) the paper's
#: (11, 13) is infeasible at β = 2: ‖M_i‖² must grow; the smallest η with η_x = 13 is
#: about 25.3 (bisection), 50 leaves a factor 2.
RIG_THEOREM2_DEFAULTS = {'counterweight': (11.0, 13.0), 'two_propeller': (50.0, 13.0)}


def design_for_rig(rig, theta0: float | None = None, beta: float = 2.0,
                   eta: float | None = None, eta_x: float | None = None, *,
                   theorem2: bool = True, rel: float = 0.10, reading: str = 'intervals',
                   **kwargs) -> SwitchedDesign:
    """The same design for either rig.

    * counterweight (yamanaka2024): θ0 defaults to the rig's θ0 (0.5236 rad); vertices
      from the printed intervals (``reading='intervals'``) or the paper's ±10 % reading
      (``reading='paper'``).
    * two_propeller (breganon2021): J, k_g, b each ±``rel`` (default 10 %) around the
      rig's nominal values, linearized at θ0 (default π/4: well inside the rig's range,
      where cos θ0 and sin θ0 are both far from 0, so gravity and u0 both matter).

    η, η_x default to :data:`RIG_THEOREM2_DEFAULTS` for the rig's model; ``theorem2=False``
    drops eq. 11. u0 = k_g sin θ0 (eq. 16) at the nominal parameters is stored.
    """
    if rig.model == 'counterweight':
        theta0 = rig.params['theta0'] if theta0 is None else _finite('theta0', theta0)
        if reading == 'intervals':
            poly = vertices_from_intervals(rig, theta0)
        elif reading == 'paper':
            poly = vertices_paper_reading(rig, rel, theta0=theta0)
        else:
            raise ValueError(f"reading must be 'intervals' or 'paper', got {reading!r}")
    else:
        theta0 = math.pi / 4 if theta0 is None else _finite('theta0', theta0)
        poly = vertices_relative(rig.k_g, rig.J, rig.b, theta0, rel)
    if theorem2:
        d_eta, d_eta_x = RIG_THEOREM2_DEFAULTS[rig.model]
        eta = d_eta if eta is None else eta
        eta_x = d_eta_x if eta_x is None else eta_x
    else:
        eta = eta_x = None
    return design_switched(poly, beta, eta, eta_x, theta0=theta0,
                           u0=u0_nominal(rig.k_g, theta0), **kwargs)


# ----------------------------------------------------------------- certification
def _theorem_constraints(A, B, X, M, beta, eta, eta_x, margin) -> list:
    """Eq. 10 (every i, and i < j) and, with η, eq. 11, for M_i given as cvxpy expressions
    (variables in a design; K_i X when the gains are fixed)."""
    N, n, m = A.shape[0], A.shape[1], B.shape[2]
    In = np.eye(n)
    cons = []
    for i in range(N):
        L = A[i] @ X - B[i] @ M[i]
        cons.append(_sym(L + L.T) + 2 * beta * X << -margin * In)
    for i in range(N):
        for j in range(i + 1, N):
            L = (A[i] + A[j]) @ X - B[i] @ M[j] - B[j] @ M[i]
            cons.append(_sym(L + L.T) + 4 * beta * X << 0)
    if eta is None:
        cons.append(X >> In)
    else:
        cons.append(_sym(cp.bmat([[eta_x * In, In], [In, X]])) >> margin * np.eye(2 * n))
        for i in range(N):
            cons.append(_sym(cp.bmat([[eta * In, M[i].T], [M[i], np.eye(m)]]))
                        >> margin * np.eye(n + m))
    return cons


def _fixed_gain_problem(A, B, K, eta, eta_x, margin):
    n = A.shape[1]
    beta = cp.Parameter(nonneg=False)
    X = cp.Variable((n, n), symmetric=True)
    M = [K[i:i + 1] @ X for i in range(A.shape[0])]
    return (cp.Problem(cp.Minimize(0), _theorem_constraints(A, B, X, M, beta, eta, eta_x,
                                                              margin)), beta, X)


def fixed_gain_feasible(vertices, gains, beta: float, eta: float | None = None,
                        eta_x: float | None = None, *, margin: float = 1e-6,
                        solver: str = 'CLARABEL', fallback: str | None = 'SCS'
                        ) -> tuple[bool, str, np.ndarray | None]:
    """Do eq. 10 (and eq. 11 if η, η_x given) hold for the given K_i with M_i = K_i X,
    X the variable? Returns (feasible, solver status, X or None)."""
    A, B = _as_vertices(vertices)
    K = _as_gains(gains, len(A), A.shape[1])
    if (eta is None) != (eta_x is None):
        raise ValueError('give both eta and eta_x or neither')
    problem, bpar, X = _fixed_gain_problem(A, B, K, eta, eta_x, margin)
    bpar.value = _finite('beta', beta)
    status, _, _, _ = _solve(problem, solver, fallback)
    ok = status in _OK
    return ok, status, (np.asarray(X.value) if ok else None)


def certified_decay_rate(vertices, gains, P=None, *, tol: float = 1e-4,
                         margin: float = 1e-9, solver: str = 'CLARABEL',
                         fallback: str | None = 'SCS') -> float:
    """The largest β for which Theorem 1's LMIs (eq. 10, i and i < j) hold with M_i = K_i X.

    * ``P is None``: X is the variable; bisection on β (to ``tol``) between a lower bound
      found by stepping down and the spectral upper bound of :func:`spectral_decay_bound`
      (eq. 10 is a generalized eigenvalue problem, quasi-convex in β). X ≥ I normalizes the
      homogeneous problem; the strict conditions use a tiny ``margin``.
    * ``P`` given: X = P⁻¹ fixed, closed form: with G_ii = A_i − B_i K_i,
      H_ij = G_ij + G_ji and P = L Lᵀ, β* = min( min_i −λmax(L⁻¹(G_iiᵀP + PG_ii)L⁻ᵀ)/2,
      min_{i<j} −λmax(L⁻¹(H_ijᵀP + PH_ij)L⁻ᵀ)/4 ) (the i<j bound is attained, the i bound
      is a supremum).

    May be negative (no decay certificate). Returns −inf if no β ≥ upper − 64 works.
    """
    A, B = _as_vertices(vertices)
    K = _as_gains(gains, len(A), A.shape[1])
    diag, cross = _closed_loops(A, B, K)
    if P is not None:
        P = _as_P(P, A.shape[1])
        Linv = np.linalg.inv(np.linalg.cholesky(P))
        vals = [-np.linalg.eigvalsh(Linv @ (G.T @ P + P @ G) @ Linv.T).max() / 2 for G in diag]
        vals += [-np.linalg.eigvalsh(Linv @ (H.T @ P + P @ H) @ Linv.T).max() / 4
                 for H in cross.values()]
        return float(min(vals))
    tol = _positive('tol', tol)
    hi = spectral_decay_bound(list(zip(A, B)), K)['bound']
    problem, bpar, _ = _fixed_gain_problem(A, B, K, None, None, margin)

    def feasible(b):
        bpar.value = b
        status, _, _, _ = _solve(problem, solver, fallback)
        return status in _OK

    step = max(1.0, abs(hi)) * 0.25
    lo = hi - step
    while not feasible(lo):
        step *= 2.0
        if step > 64.0:
            return -math.inf
        hi, lo = lo, hi - step
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            lo = mid
        else:
            hi = mid
    return float(lo)


def hysteresis_decay_bound(beta: float, band: float, g_max: float) -> float:
    """Decay rate still guaranteed (for r0 = 0) with the hysteresis band of
    :class:`SwitchedController`: σ is kept while f_σ ≤ f_min + band·V, so
    V' ≤ −2βV + 2 g(α) band V and the rate drops to β − g_max·band (g_max = max 1/J)."""
    return _finite('beta', beta) - _finite('g_max', g_max) * _finite('band', band)


# ----------------------------------------------------------------- published gains
def published_gains() -> np.ndarray:
    """Eq. 15: K_1 … K_8 (rows), as printed."""
    return np.array(_K_EQ15, dtype=float)


def check_published_gains(beta: float = 2.0, eta: float = 11.0, eta_x: float = 13.0,
                          vertices: Polytope | None = None) -> dict:
    """Check eq. 15 against eq. 10 on the printed eq. 8 vertices, with the printed B order
    and with B odd/even swapped. Report dict, per ordering:

    ``diag_abscissa`` (max Re eig(A_i − B_i K_i), i = 1..8), ``slow_vertices`` (1-based i
    whose diagonal loop is slower than −β: eq. 10 (i) is then infeasible for every X),
    ``cross_abscissa_max``, ``spectral_bound`` (upper bound on β), ``feasible_at_beta`` and
    ``status_at_beta`` (eq. 10 with X free, M_i = K_i X), ``feasible_theorem2`` (also with
    eq. 11 at η, η_x), ``certified_beta`` (:func:`certified_decay_rate`, X free),
    ``min_diag_eig`` (per i, the eigenvalue with the largest real part). Also
    ``relabelings``: the spectral bound for each of the 8 ways of flipping the three
    binary vertex digits (a21, a22, b), and ``consistent`` — the orderings for which eq. 10
    is feasible at β.
    """
    base = printed_vertices() if vertices is None else vertices
    K = published_gains()
    out: dict = {'beta': beta, 'eta': eta, 'eta_x': eta_x, 'orderings': {}}
    for name, poly in (('printed', base), ('b_swapped', swap_b(base))):
        spec = spectral_decay_bound(poly, K)
        ok, status, _ = fixed_gain_feasible(poly, K, beta)
        ok2, status2, _ = fixed_gain_feasible(poly, K, beta, eta, eta_x)
        eig = closed_loop_eigenvalues(poly, K)
        lead = [complex(e[i][np.argmax(e[i].real)]) for i, e in enumerate(eig)]
        out['orderings'][name] = {
            'diag_abscissa': [float(v) for v in spec['diag_abscissa']],
            'slow_vertices': [i + 1 for i, v in enumerate(spec['diag_abscissa']) if v > -beta],
            'cross_abscissa_max': spec['cross_abscissa_max'],
            'spectral_bound': spec['bound'],
            'feasible_at_beta': ok, 'status_at_beta': status,
            'feasible_theorem2': ok2, 'status_theorem2': status2,
            'certified_beta': certified_decay_rate(poly, K),
            'min_diag_eig': lead,
        }
    rel = {}
    for flips in itertools.product((0, 1), repeat=3):
        perm = [((i >> 2 & 1) ^ flips[0]) * 4 + ((i >> 1 & 1) ^ flips[1]) * 2
                + ((i & 1) ^ flips[2]) for i in range(len(base))]
        poly = Polytope(base.A[perm], base.B[perm], base.a21, base.a22, base.b2, 'relabeled')
        rel[flips] = spectral_decay_bound(poly, K)['bound']
    out['relabelings'] = rel
    out['consistent'] = [k for k, v in out['orderings'].items() if v['feasible_at_beta']]
    return out


def published_design(ordering: str = 'b_swapped', beta: float = 2.0,
                     eta: float | None = 11.0, eta_x: float | None = 13.0, *,
                     theta0: float = 0.5236, u0: float | None = None,
                     vertices: Polytope | None = None) -> SwitchedDesign:
    """Eq. 15 gains with a P for the switching law.

    The paper prints K_i but not P, and eq. 14 needs P. Any X satisfying eq. 10 (and 11)
    with M_i = K_i X certifies the gains; this takes the one Clarabel returns for the
    feasibility problem at β (default 2) with Theorem 2 (η = 11, η_x = 13), on the printed
    eq. 8 vertices in the given ``ordering`` ('b_swapped', the only one that is feasible,
    or 'printed', which raises :class:`DesignError`). u0 defaults to eq. 16 nominal
    (0.0716 N m for yamanaka2024).
    """
    base = printed_vertices() if vertices is None else vertices
    if ordering == 'b_swapped':
        poly = swap_b(base)
    elif ordering == 'printed':
        poly = base
    else:
        raise ValueError(f"ordering must be 'printed' or 'b_swapped', got {ordering!r}")
    K = published_gains()
    t0 = time.perf_counter()
    ok, status, X = fixed_gain_feasible(poly, K, beta, eta, eta_x)
    total = time.perf_counter() - t0
    if not ok:
        raise DesignError(f'eq. 15 gains are not certified at beta={beta} with the '
                          f'{ordering} vertex ordering', status, 'CLARABEL')
    X = _sym(np.asarray(X))
    P = np.linalg.inv(X)
    if u0 is None:
        from aeropend_plant.rig import load_rig
        rig = load_rig('yamanaka2024')
        u0 = u0_nominal(rig.k_g, theta0)
    return SwitchedDesign(vertices=poly, gains=K, P=_sym(P), beta=beta, eta=eta, eta_x=eta_x,
                          solver='CLARABEL', solve_time_s=math.nan, setup_time_s=total,
                          status=status, theta0=theta0, u0=u0, X=X)


# ----------------------------------------------------------------- switching law
def switching_functions(x, P, gains, b0=None) -> np.ndarray:
    """Eq. 14: f_i(x̂) = −x̂ᵀ P B0 K_i x̂ for every i (B0 defaults to [0, 1, 0]ᵀ)."""
    x = np.asarray(x, dtype=float).ravel()
    Bv = (B0 if b0 is None else np.asarray(b0, dtype=float)).ravel()
    s = float(x @ np.asarray(P, dtype=float) @ Bv)
    return -s * (np.asarray(gains, dtype=float) @ x)


def switching_index(f: np.ndarray, current: int | None = None, band: float = 0.0,
                    V: float = 0.0) -> int:
    """0-based σ from the switching functions ``f``.

    band = 0: argmin with the smallest index among ties (eq. 12's argmin*). band > 0:
    keep ``current`` unless some index beats it by more than band·V (V = x̂ᵀPx̂); then
    move to the smallest-index minimizer.
    """
    i_min = int(np.argmin(f))          # numpy returns the first (smallest) minimizer
    if band <= 0.0 or current is None:
        return i_min
    return i_min if f[current] - f[i_min] > band * V else current


def filtered_derivative(omega_hat, d, tau: float, dt: float, method: str):
    """The next velocity estimate from the angle's increment ``d`` over one sample: s/(τ s
    + 1) discretized by backward Euler (``'backward'``) or Tustin (``'tustin'``). Floats or
    arrays alike (``batch`` runs it over many cases), the same operations either way."""
    if method == 'backward':
        return (tau * omega_hat + d) / (tau + dt)
    return ((2 * tau - dt) * omega_hat + 2 * d) / (2 * tau + dt)


class SwitchedController:
    """Eq. 12/14 switched state feedback with integral action, u = u0 − K_σ x̂.

    ``SwitchedController(design)`` or ``SwitchedController(gains=..., P=..., u0=...,
    theta0=...)``. ``step(theta, omega, r)`` takes the *absolute* angle θ and reference r
    (rad) and returns (u, σ): the commanded torque (not clamped: the actuator does that)
    and the 1-based gain index.

    * x̂ = [θ − θ0, θ', ξ]; r0 = r − θ0 (module docstring).
    * Velocity: the encoder gives θ only. If ``omega`` is None it is estimated:
      ``velocity_method='backward'`` (default) is the backward-Euler discretization of
      s/(τ s + 1): ω̂_k = (τ ω̂_{k−1} + θ_k − θ_{k−1})/(τ + dt); τ = ``velocity_tau``
      (default 0: the plain backward difference, half a sample late). ``'tustin'`` is the
      bilinear discretization of the same filter (needs τ > 0). ω̂ starts at 0.
    * Integrator: ``'forward'`` (default) forward Euler, ξ_{k+1} = ξ_k + dt (x1_k − r0_k),
      u_k uses ξ_k (strictly causal); ``'trapezoid'``: ξ_k = ξ_{k−1} + dt/2 (e_k + e_{k−1}),
      u_k uses ξ_k. ξ starts at 0. No anti-windup (the paper has none).
    * Hysteresis (``hysteresis`` = band ≥ 0, dimensionless): keep the current σ unless
      another index lowers f by more than band·V(x̂), V = x̂ᵀPx̂ — f is quadratic in x̂, so
      the band scales with the state like f does and the rule is scale-invariant. 0 is
      the paper's law exactly (smallest index on ties). Cost: the guaranteed decay rate
      (r0 = 0) drops to β − g_max·band, :func:`hysteresis_decay_bound`.
    """

    def __init__(self, design: SwitchedDesign | None = None, *, gains=None, P=None,
                 B0=None, u0: float | None = None, theta0: float | None = None,
                 hysteresis: float = 0.0, dt: float = 1e-3, velocity_tau: float = 0.0,
                 velocity_method: str = 'backward', integrator: str = 'forward'):
        if design is not None:
            if gains is not None or P is not None:
                raise ValueError('give a design or gains + P, not both')
            gains, P = design.gains, design.P
            u0 = design.u0 if u0 is None else u0
            theta0 = design.theta0 if theta0 is None else theta0
        if gains is None or P is None:
            raise ValueError('need a design, or both gains and P')
        K = np.asarray(gains, dtype=float)
        if K.ndim != 2 or K.shape[0] < 1 or not np.all(np.isfinite(K)):
            raise ValueError(f'gains must be a finite N x n array, got shape {K.shape}')
        n = K.shape[1]
        self.P = _as_P(P, n)
        self.K = K
        Bv = B0 if B0 is not None else np.eye(n)[:, 1:2]
        Bv = np.asarray(Bv, dtype=float).reshape(-1)
        if Bv.shape != (n,) or not np.all(np.isfinite(Bv)):
            raise ValueError(f'B0 must be a finite {n}-vector, got {Bv!r}')
        if n != 3:
            raise ValueError(f'the aeropendulum state has 3 elements, got gains with {n}')
        self.B0 = Bv
        if u0 is None or theta0 is None:
            raise ValueError('u0 and theta0 are needed (eq. 16 and the operating point)')
        self.u0, self.theta0 = _finite('u0', u0), _finite('theta0', theta0)
        self.hysteresis = _finite('hysteresis', hysteresis)
        if self.hysteresis < 0.0:
            raise ValueError(f'hysteresis must be >= 0, got {hysteresis}')
        self.dt = _positive('dt', dt)
        self.velocity_tau = _finite('velocity_tau', velocity_tau)
        if self.velocity_tau < 0.0:
            raise ValueError(f'velocity_tau must be >= 0, got {velocity_tau}')
        if velocity_method not in ('backward', 'tustin'):
            raise ValueError(f"velocity_method must be 'backward' or 'tustin', got "
                             f"{velocity_method!r}")
        if velocity_method == 'tustin' and self.velocity_tau <= 0.0:
            raise ValueError('the Tustin derivative needs velocity_tau > 0 (its pole is at '
                             '-1 for tau = 0)')
        if integrator not in ('forward', 'trapezoid'):
            raise ValueError(f"integrator must be 'forward' or 'trapezoid', got {integrator!r}")
        self.velocity_method, self.integrator = velocity_method, integrator
        # plain-float copies for the 1 kHz loop
        self._K = [tuple(float(v) for v in row) for row in K]
        self._c = tuple(float(v) for v in self.P @ Bv)      # P B0, so s = x̂ᵀ P B0
        self._P = [tuple(float(v) for v in row) for row in self.P]
        self.reset()

    def reset(self) -> None:
        self.xi = 0.0
        self.omega_hat = 0.0
        self.sigma: int | None = None          # 0-based internally
        self._theta_prev: float | None = None
        self._e_prev: float | None = None
        self.last_state = (0.0, 0.0, 0.0)
        self.last_f: tuple[float, ...] = ()
        self._last_u = 0.0

    def _law(self, x, current: int | None):
        """Eq. 12/14 at x̂ = x: (σ, f, K x̂), σ 0-based. The smallest index among the
        minimizers of f_i = −x̂ᵀ P B0 K_i x̂; with a hysteresis band the ``current`` σ is
        kept unless another gain lowers f by more than band·x̂ᵀPx̂."""
        x1, x2, xi = x
        s = self._c[0] * x1 + self._c[1] * x2 + self._c[2] * xi
        kx = [k[0] * x1 + k[1] * x2 + k[2] * xi for k in self._K]
        f = [-s * v for v in kx]
        i_min = 0
        for i in range(1, len(f)):   # strict < keeps the first of equal minimizers
            if f[i] < f[i_min]:
                i_min = i
        if self.hysteresis > 0.0 and current is not None:
            V = sum(x[a] * self._P[a][b] * x[b] for a in range(3) for b in range(3))
            if f[current] - f[i_min] <= self.hysteresis * V:
                return current, f, kx
        return i_min, f, kx

    def track(self, u_applied: float) -> None:
        """Bumpless transfer: set ξ so that the last output u0 − K_σ x̂ would have been the
        ``u_applied`` that really drove the plant. A no-op when it was our own output.

        σ depends on ξ through the switching law, so a ξ solved for the old σ may make the
        law pick another gain, whose output is far from u_applied when x̂ is large. For
        each gain i the ξ_i giving u_applied is solved, and the one the law itself would
        pick at (x1, x2, ξ_i) is taken (the nearest such ξ_i if several); if none is
        self-consistent, the ξ_i whose law-chosen output lands closest to u_applied.
        Near the switching surface the paper's law (no hysteresis) may have no consistent
        gain at all: it reaches the equilibrium torque only by chattering between gains,
        and no single-sample transfer is bumpless; a hysteresis band restores one.
        """
        if self.sigma is None:
            return
        u_applied = _finite('u_applied', u_applied)
        if u_applied == self._last_u:
            return
        x1, x2, xi_last = self.last_state
        increment = self.xi - xi_last      # the integration done after the last output
        best = None
        for i, (k1, k2, k3) in enumerate(self._K):
            if k3 == 0.0:
                continue
            xi = (self.u0 - k1 * x1 - k2 * x2 - u_applied) / k3
            j, _, kx = self._law((x1, x2, xi), i)
            u_j = self.u0 - kx[j]
            key = (j != i, abs(u_j - u_applied) if j != i else abs(xi - xi_last))
            if best is None or key < best[0]:
                best = (key, xi, j)
        if best is None:
            return
        _, xi, sigma = best
        self.xi = xi + increment
        self.sigma = sigma
        self.last_state = (x1, x2, xi)
        self._last_u = u_applied

    def _velocity(self, theta: float) -> float:
        if self._theta_prev is None:
            self._theta_prev = theta
            return self.omega_hat
        w = filtered_derivative(self.omega_hat, theta - self._theta_prev, self.velocity_tau,
                                self.dt, self.velocity_method)
        self._theta_prev = theta
        self.omega_hat = w
        return w

    def step(self, theta: float, omega: float | None, r: float) -> tuple[float, int]:
        """One sample: (u, σ) with σ 1-based."""
        theta, r = _finite('theta', theta), _finite('r', r)
        w_est = self._velocity(theta)
        w = w_est if omega is None else _finite('omega', omega)
        x1 = theta - self.theta0
        e = x1 - (r - self.theta0)                       # ξ' = x1 − r0 = θ − r
        if self.integrator == 'trapezoid':
            if self._e_prev is not None:
                self.xi += 0.5 * self.dt * (e + self._e_prev)
            self._e_prev = e
        x = (x1, w, self.xi)
        sigma, f, kx = self._law(x, self.sigma)
        self.sigma = sigma
        u = self.u0 - kx[sigma]
        if self.integrator == 'forward':
            self.xi += self.dt * e
        self.last_state, self.last_f = x, tuple(f)
        self._last_u = u
        return u, sigma + 1


# ----------------------------------------------------------------- reference, simulation
def reference_eq17(t: float) -> float:
    """Eq. 17: 0.3490 rad on [0, 10], 0.5235 on (10, 20), 0.3490 on [20, 30],
    0.5235 on (30, 40], 0.3490 otherwise (t > 40)."""
    if 0.0 <= t <= 10.0:
        return 0.3490
    if 10.0 < t < 20.0:
        return 0.5235
    if 20.0 <= t <= 30.0:
        return 0.3490
    if 30.0 < t <= 40.0:
        return 0.5235
    return 0.3490


@dataclass
class SimulationResult:
    """Samples k = 0 … n−1 at t_k = k dt: measured θ_k (as the controller saw it, before the
    sample's torque acts), true θ'_k, commanded and applied torque, σ (1-based), r."""

    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    u: np.ndarray          # torque applied to the rod (after the actuator clamp)
    u_cmd: np.ndarray      # torque the controller asked for
    sigma: np.ndarray
    r: np.ndarray


def simulate(rig, controller: SwitchedController, reference_fn: Callable[[float], float],
             t_final: float, dt: float | None = None, theta_init: float = 0.0, *,
             omega_init: float = 0.0, encoder=None, measure_velocity: bool = False,
             substeps: int = 10, actuator: str = 'motor') -> SimulationResult:
    """Closed loop on the nonlinear model eq. 1 (``aeropend_plant.model.Pendulum``, RK4,
    torque held over each sample).

    ``actuator='motor'`` applies the motor node's default allocation: for the counterweight
    rig ``passthrough`` (torque clamped to [0, τ_max]), for the two-propeller rig
    ``differential`` through the voltage fits; ``'ideal'`` applies the command unchanged.
    The controller gets θ (through ``encoder.measure`` if given) and θ' only if
    ``measure_velocity``.
    """
    from aeropend_plant.model import Pendulum
    from aeropend_plant.motor import MotorAllocator

    dt = controller.dt if dt is None else _positive('dt', dt)
    if abs(dt - controller.dt) > 1e-12 * dt:
        raise ValueError(f'dt {dt} differs from the controller dt {controller.dt}')
    t_final = _positive('t_final', t_final)
    n = int(round(t_final / dt))
    if actuator == 'motor':
        if rig.has_voltage_model:
            alloc = MotorAllocator('differential', left_fit=rig.left_fit,
                                   right_fit=rig.right_fit)
        else:
            alloc = MotorAllocator('passthrough', tau_max=rig.tau_max)
        apply = lambda u: alloc.allocate(u).tau_applied  # noqa: E731
    elif actuator == 'ideal':
        apply = lambda u: u  # noqa: E731
    else:
        raise ValueError(f"actuator must be 'motor' or 'ideal', got {actuator!r}")
    plant = Pendulum(rig, theta=_finite('theta_init', theta_init),
                     omega=_finite('omega_init', omega_init), substeps=substeps)
    t = np.arange(n) * dt
    th, om, ua, uc, sg, rr = (np.empty(n) for _ in range(6))
    sg = np.empty(n, dtype=int)
    for k in range(n):
        tk = k * dt
        meas = encoder.measure(plant.theta) if encoder is not None else plant.theta
        r = reference_fn(tk)
        u, s = controller.step(meas, plant.omega if measure_velocity else None, r)
        tau = apply(u)
        th[k], om[k], ua[k], uc[k], sg[k], rr[k] = meas, plant.omega, tau, u, s, r
        plant.advance(tau, dt)
    return SimulationResult(t, th, om, ua, uc, sg, rr)


def segment_metrics(result: SimulationResult, boundaries: Sequence[float],
                    theta_init: float | None = None, sse_window: float = 1.0) -> list[dict]:
    """Per segment [b_k, b_{k+1}) of a piecewise-constant reference: the step from the
    previous segment's reference (or ``theta_init``/θ(0) for the first) to this one.

    ``overshoot_pct`` = 100·max(0, max((θ − r)·sign(step)))/|step|; ``sse`` = |θ − r| at
    the segment's last sample; ``sse_max`` = max |θ − r| over its last ``sse_window`` s.
    """
    t, th, r = result.t, result.theta, result.r
    out = []
    prev = th[0] if theta_init is None else theta_init
    for a, b in zip(boundaries[:-1], boundaries[1:]):
        idx = np.nonzero((t >= a) & (t < b))[0]
        if len(idx) < 2:
            raise ValueError(f'segment [{a}, {b}) has fewer than two samples')
        seg_r = r[idx[len(idx) // 2]]
        step = seg_r - prev
        err = th[idx] - seg_r
        over = 100.0 * max(0.0, float(np.max(err * np.sign(step)))) / abs(step) \
            if step != 0 else 0.0
        tail = idx[t[idx] >= t[idx[-1]] - sse_window]
        out.append({'t0': a, 't1': b, 'r_from': float(prev), 'r_to': float(seg_r),
                    'overshoot_pct': over, 'sse': float(abs(err[-1])),
                    'sse_max': float(np.max(np.abs(th[tail] - seg_r)))})
        prev = seg_r
    return out


def sigma_fractions(sigma: np.ndarray, N: int = 8) -> np.ndarray:
    """Fraction of samples spent on each σ = 1 … N."""
    sigma = np.asarray(sigma, dtype=int)
    return np.bincount(sigma - 1, minlength=N)[:N] / max(1, len(sigma))


def chattering(result: SimulationResult, t_from: float, t_to: float) -> dict:
    """Switching activity on [t_from, t_to): σ changes per second, applied/commanded torque
    peak-to-peak, and the number of distinct σ used."""
    m = (result.t >= t_from) & (result.t < t_to)
    if m.sum() < 2:
        raise ValueError(f'window [{t_from}, {t_to}) has fewer than two samples')
    s = result.sigma[m]
    dur = m.sum() * (result.t[1] - result.t[0])
    return {'switches_per_s': float(np.count_nonzero(np.diff(s))) / dur,
            'ripple_pp': float(np.ptp(result.u[m])),
            'ripple_cmd_pp': float(np.ptp(result.u_cmd[m])),
            'sigmas': sorted(set(int(v) for v in s))}
