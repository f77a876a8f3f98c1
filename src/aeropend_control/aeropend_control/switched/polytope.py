"""The uncertain model of Yamanaka et al. (2024) as a polytope.

The integral-augmented linearization (eq. 1-6), its 8 vertices (eq. 7-8) under the
paper's readings of the parameter uncertainty, u0 (eq. 16), and the check of vertices
given by hand.

Model (eq. 1-6)
---------------
Eq. 1 is ``I θ'' = g(−m1 L1 + m2 L2) sin θ − b θ' + τ``, i.e. the rig module's
``J θ'' = −k_g sin θ − b θ' + τ`` with J = I and k_g = (m1 L1 − m2 L2) g. Linearized at
(θ, θ', τ) = (θ0, 0, u0) (eq. 2-3), with x1 = θ − θ0, x2 = θ', u = τ − u0, and augmented
with the integral state ξ (eq. 5-6)::

    d/dt [x1, x2, ξ] = [[0, 1, 0], [a21, a22, 0], [1, 0, 0]] [x1, x2, ξ]
                       + [0, b2, 0] u − [0, 0, r0]

    a21 = (g/I)(−m1 L1 + m2 L2) cos θ0 = −(k_g/J) cos θ0,  a22 = −b/J,  b2 = 1/J.

How the reference enters: eq. 5 writes ξ' = C x − r0 with C x = x1 = θ − θ0, so ξ' is the
tracking error θ − r only if r0 = r − θ0, the reference *measured from the operating
point*. Feeding the absolute angle r as r0 makes the integrator settle at x1 = r, i.e.
θ = r + θ0 (with θ0 = 0.5236 rad, 30° too high). ``law.SwitchedController`` takes the
absolute r and forms r0 = r − θ0 itself.

Polytope (eq. 7-8)
------------------
Three elements of eq. 6 are uncertain (s = 3, N = 2^3 = 8): a21, a22 and b2, each
bounded independently (an over-bounding box; I enters all three). Vertex order of eq. 8,
i = 1 … 8 with i − 1 = 4 s21 + 2 s22 + sb:

* s21 = 0: a21 at its upper end (−9.6341), 1: lower end (−31.0361)  → A1=A2, …, A7=A8
* s22 = 0: a22 upper end (−1.2347), 1: lower end (−1.8444)
* sb  = 0: b2 lower end (139.9890, odd vertices), 1: upper end (171.0977, even vertices)

Two readings of the parameter uncertainty (:func:`explain_printed_vertices` compares
them with the print; the numbers are in docs/notes/yamanaka2024.md):

* :func:`vertices_from_intervals`: the intervals printed above eq. 7 (the rig file's
  ``*_range``). They do *not* give the b2 of eq. 8.
* :func:`vertices_paper_reading`: ±10 % around every parameter, with the inertia I derived
  from the printed b2 (:func:`unrounded_inertia_from_print`). It reproduces the printed a22
  and b2 to all digits, so it is the reading the paper used; no reading reproduces its a21
  exactly, and the rounded I = 0.0065 comes closest (``a21_inertia='unrounded'``
  switches).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from aeropend_msgs_util.checks import finite as _finite
from aeropend_msgs_util.checks import positive as _positive

# ----------------------------------------------------------------- printed numbers
#: Eq. 8 as printed: a21 (A1..A4, A5..A8), a22 (A1,A2,A5,A6 / A3,A4,A7,A8), b2 (odd / even).
PRINTED_A21 = (-9.6341, -31.0361)
PRINTED_A22 = (-1.2347, -1.8444)
PRINTED_B2 = (139.9890, 171.0977)
#: Sec. 4: u0 from the extreme parameter values.
U0_MIN, U0_MAX = 0.0397, 0.1047


# ----------------------------------------------------------------- input checks
def _interval(name: str, lo: float, hi: float) -> tuple[float, float]:
    lo, hi = _finite(f'{name} lower', lo), _finite(f'{name} upper', hi)
    if lo > hi:
        raise ValueError(f'{name} interval must have lower <= upper, got [{lo}, {hi}]')
    return lo, hi


# ----------------------------------------------------------------- model (eq. 3, 6)
def augmented_matrices(
    k_g: float, J: float, b: float, theta0: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 6: (Ā, B̄) of the integral-augmented linearization at θ0.

    x̂ = [θ − θ0, θ', ξ], ξ' = x1 − r0 (r0 = r − θ0, see the module docstring);
    a21 = −(k_g/J) cos θ0 (for the counterweight rig (g/I)(−m1 L1 + m2 L2) cos θ0),
    a22 = −b/J, b2 = 1/J.
    """
    k_g, b, theta0 = _finite('k_g', k_g), _finite('b', b), _finite('theta0', theta0)
    J = _positive('J', J)
    A = np.array([[0.0, 1.0, 0.0], [-(k_g / J) * math.cos(theta0), -b / J, 0.0], [1.0, 0.0, 0.0]])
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
        return iter(zip(self.A, self.B, strict=True))

    @property
    def g_max(self) -> float:
        """max_i g_i with B̄_i = B0 g_i (eq. 13): the largest input gain 1/J."""
        return float(np.max(self.B[:, 1, 0]))


def polytope_vertices(
    a21: tuple[float, float],
    a22: tuple[float, float],
    b2: tuple[float, float],
    *,
    reading: str = '',
    theta0: float | None = None,
) -> Polytope:
    """Build the 2^3 vertices from the three (lower, upper) element ranges, in eq. 8's order.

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
        raise ValueError(
            f"rig '{rig.name}' is a {rig.model} rig; this needs the "
            f'counterweight model (Yamanaka 2024)'
        )
    return rig.params


def _a21_box(L1, L2, m1, m2, inertia, g, theta0) -> tuple[float, float]:
    """Return the extremes of (g/I)(−m1 L1 + m2 L2) cos θ0 over a box of the parameters.

    It is monotone in each parameter, so the 2^5 corners suffice.
    """
    vals = [
        (g / i) * (-a * c + d * bb) * math.cos(theta0)
        for c, bb, a, d, i in itertools.product(L1, L2, m1, m2, inertia)
    ]
    return min(vals), max(vals)


def vertices_from_intervals(rig, theta0: float | None = None) -> Polytope:
    """Eq. 8 from the intervals printed above eq. 7 (the rig's ``*_range``).

    a21 over the box of L1, L2, m1, m2, I; a22 = −b/I over b, I; b2 = 1/I over I.
    For yamanaka2024: a21 ∈ [−31.3009, −9.7251], a22 ∈ [−1.8621, −1.2394],
    b2 ∈ [140.845, 172.414] — not the printed eq. 8.
    """
    p = _counterweight(rig)
    theta0 = _finite('theta0', p['theta0'] if theta0 is None else theta0)
    i_range, bint = p['I_range'], p['b_range']
    a21 = _a21_box(
        p['L1_range'], p['L2_range'], p['m1_range'], p['m2_range'], i_range, p['g'], theta0
    )
    a22 = (-bint[1] / i_range[0], -bint[0] / i_range[1])
    b2 = (1.0 / i_range[1], 1.0 / i_range[0])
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


def vertices_paper_reading(
    rig,
    rel: float = 0.10,
    I_unrounded: float | None = None,
    *,
    a21_inertia: str = 'nominal',
    theta0: float | None = None,
) -> Polytope:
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
    a21 = _a21_box(
        box(p['L1']), box(p['L2']), box(p['m1']), box(p['m2']), box(I_a21), p['g'], theta0
    )
    b = p['b']
    a22 = (-(1.0 + rel) * b / ((1.0 - rel) * Iu), -(1.0 - rel) * b / ((1.0 + rel) * Iu))
    b2 = (1.0 / ((1.0 + rel) * Iu), 1.0 / ((1.0 - rel) * Iu))
    return polytope_vertices(
        a21, a22, b2, reading=f'paper(rel={rel}, a21 I={a21_inertia})', theta0=theta0
    )


def vertices_relative(
    k_g: float, J: float, b: float, theta0: float, rel: float = 0.10
) -> Polytope:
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
    return polytope_vertices(
        (min(vals), max(vals)), a22, b2, reading=f'relative(rel={rel})', theta0=theta0
    )


def printed_vertices() -> Polytope:
    """Eq. 8 exactly as printed (4 decimals)."""
    return polytope_vertices(
        (PRINTED_A21[1], PRINTED_A21[0]),
        (PRINTED_A22[1], PRINTED_A22[0]),
        PRINTED_B2,
        reading='printed',
        theta0=0.5236,
    )


def swap_b(vertices: Polytope) -> Polytope:
    """Return the same polytope with the B̄ of odd and even vertices exchanged (B1 ↔ B2, …)."""
    B = vertices.B.reshape(-1, 2, 3, 1)[:, ::-1].reshape(vertices.B.shape)
    return Polytope(
        vertices.A.copy(),
        B.copy(),
        vertices.a21,
        vertices.a22,
        vertices.b2[::-1],
        vertices.reading + '+b_swapped',
        vertices.theta0,
    )


def u0_nominal(k_g: float, theta0: float) -> float:
    """Eq. 16: u0 = −g(−m1 L1 + m2 L2) sin θ0 = k_g sin θ0 (the equilibrium torque)."""
    return _finite('k_g', k_g) * math.sin(_finite('theta0', theta0))


def u0_range(
    rig, reading: str = 'intervals', rel: float = 0.10, g: float | None = None
) -> tuple[float, float]:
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
        entry: dict[str, object] = {}
        for key in ('a21', 'a22', 'b2'):
            got, ref = np.array(getattr(poly, key)), np.array(getattr(printed, key))
            entry[key] = tuple(float(v) for v in got)
            entry[f'{key}_abs_err'] = float(np.max(np.abs(got - ref)))
            entry[f'{key}_rel_err'] = float(np.max(np.abs(got - ref) / np.abs(ref)))
        out['readings'][name] = entry
    out['u0_range'] = {
        'intervals': u0_range(rig, 'intervals'),
        'paper': u0_range(rig, 'paper'),
        'paper_g9.8': u0_range(rig, 'paper', g=9.8),
        'printed': (U0_MIN, U0_MAX),
    }
    return out


# ----------------------------------------------------------------- vertices as given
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
        raise ValueError(
            f'vertices must be N square A_i and N column B_i, got A {A.shape}, B {B.shape}'
        )
    if B.shape[2] != 1:
        raise ValueError('only single-input vertices (B_i is n x 1) are supported')
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ValueError('vertices must be finite')
    return A, B
