"""The published design of Yamanaka et al. (2024).

The gains of eq. 15, checked against eq. 10 on the printed vertices
(:func:`check_published_gains`), and a P for the switching law, which eq. 14 needs and the
paper does not print: :func:`published_design` takes the X that Clarabel returns for
eq. 10-11 with the eq. 15 gains fixed (β = 2, η = 11, η_x = 13, B values of odd and even
vertices swapped, the order in which eq. 10 is feasible). What the check finds, and how
much the choice of certificate matters: docs/notes/yamanaka2024.md.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from .lmi import (
    DesignError,
    SwitchedDesign,
    _sym,
    certified_decay_rate,
    closed_loop_eigenvalues,
    fixed_gain_feasible,
    spectral_decay_bound,
)
from .polytope import Polytope, printed_vertices, swap_b, u0_nominal

# Eq. 15.
_K_EQ15 = (
    (0.2865, 0.0534, 0.5174),
    (0.3278, 0.0640, 0.6242),
    (0.2874, 0.0499, 0.5187),
    (0.3223, 0.0596, 0.6169),
    (0.1466, 0.0518, 0.5010),
    (0.1968, 0.0648, 0.6332),
    (0.1439, 0.0473, 0.4943),
    (0.1829, 0.0587, 0.6109),
)


# ----------------------------------------------------------------- published gains
def published_gains() -> np.ndarray:
    """Eq. 15: K_1 … K_8 (rows), as printed."""
    return np.array(_K_EQ15, dtype=float)


def check_published_gains(
    beta: float = 2.0, eta: float = 11.0, eta_x: float = 13.0, vertices: Polytope | None = None
) -> dict:
    """Check eq. 15 against eq. 10 on the printed eq. 8 vertices, in both B orders.

    The B order as printed, and with B's odd and even vertices swapped. The report is a
    dict, per ordering: ``diag_abscissa`` (max Re eig(A_i − B_i K_i), i = 1..8),
    ``slow_vertices`` (1-based i whose diagonal loop is slower than −β: eq. 10 (i) is then
    infeasible for every X), ``cross_abscissa_max``, ``spectral_bound`` (upper bound on β),
    ``feasible_at_beta`` and ``status_at_beta`` (eq. 10 with X free, M_i = K_i X),
    ``feasible_theorem2`` (also with eq. 11 at η, η_x), ``certified_beta``
    (``lmi.certified_decay_rate``, X free), ``min_diag_eig`` (per i, the eigenvalue with the
    largest real part). Also ``relabelings``: the spectral bound for each of the 8 ways of
    flipping the three binary vertex digits (a21, a22, b), and ``consistent`` — the
    orderings for which eq. 10 is feasible at β.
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
            'feasible_at_beta': ok,
            'status_at_beta': status,
            'feasible_theorem2': ok2,
            'status_theorem2': status2,
            'certified_beta': certified_decay_rate(poly, K),
            'min_diag_eig': lead,
        }
    rel = {}
    for flips in itertools.product((0, 1), repeat=3):
        perm = [
            ((i >> 2 & 1) ^ flips[0]) * 4 + ((i >> 1 & 1) ^ flips[1]) * 2 + ((i & 1) ^ flips[2])
            for i in range(len(base))
        ]
        poly = Polytope(base.A[perm], base.B[perm], base.a21, base.a22, base.b2, 'relabeled')
        rel[flips] = spectral_decay_bound(poly, K)['bound']
    out['relabelings'] = rel
    out['consistent'] = [k for k, v in out['orderings'].items() if v['feasible_at_beta']]
    return out


def published_design(
    ordering: str = 'b_swapped',
    beta: float = 2.0,
    eta: float | None = 11.0,
    eta_x: float | None = 13.0,
    *,
    theta0: float = 0.5236,
    u0: float | None = None,
    vertices: Polytope | None = None,
) -> SwitchedDesign:
    """Eq. 15 gains with a P for the switching law.

    The paper prints K_i but not P, and eq. 14 needs P. Any X satisfying eq. 10 (and 11)
    with M_i = K_i X certifies the gains; this takes the one Clarabel returns for the
    feasibility problem at β (default 2) with Theorem 2 (η = 11, η_x = 13), on the printed
    eq. 8 vertices in the given ``ordering`` ('b_swapped', the only one that is feasible,
    or 'printed', which raises ``lmi.DesignError``). u0 defaults to eq. 16 nominal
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
        raise DesignError(
            f'eq. 15 gains are not certified at beta={beta} with the {ordering} vertex ordering',
            status,
            'CLARABEL',
        )
    X = _sym(np.asarray(X))
    P = np.linalg.inv(X)
    if u0 is None:
        from aeropend_plant.rig import load_rig

        rig = load_rig('yamanaka2024')
        u0 = u0_nominal(rig.k_g, theta0)
    return SwitchedDesign(
        vertices=poly,
        gains=K,
        P=_sym(P),
        beta=beta,
        eta=eta,
        eta_x=eta_x,
        solver='CLARABEL',
        solve_time_s=math.nan,
        setup_time_s=total,
        status=status,
        theta0=theta0,
        u0=u0,
        X=X,
    )
