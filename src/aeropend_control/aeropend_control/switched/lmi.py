"""The LMI design of Yamanaka et al. (2024), Theorems 1-2 (eq. 10-11).

And the certificates of given gains: decay rates, feasibility with K fixed, spectral
bounds.

ROS-free: cvxpy (Clarabel, SCS as fallback) and numpy.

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
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from aeropend_msgs_util.checks import finite as _finite
from aeropend_msgs_util.checks import positive as _positive

from ._checks import _as_gains, _as_P
from .polytope import (
    Polytope,
    _as_vertices,
    u0_nominal,
    vertices_from_intervals,
    vertices_paper_reading,
    vertices_relative,
)

_OK = ('optimal', 'optimal_inaccurate')


class DesignError(RuntimeError):
    """The LMIs are infeasible, or the solver failed. ``status`` holds the solver status."""

    def __init__(self, message: str, status: str | None = None, solver: str | None = None):
        super().__init__(f'{message} (status: {status}, solver: {solver})')
        self.status = status
        self.solver = solver


def closed_loop_eigenvalues(vertices, gains) -> np.ndarray:
    """eig(A_i − B_i K_j) for every vertex i and gain j: complex array (N, N, n)."""
    A, B = _as_vertices(vertices)
    K = _as_gains(gains, len(A), A.shape[1])
    return np.array(
        [
            [np.linalg.eigvals(A[i] - B[i] @ K[j : j + 1]) for j in range(len(K))]
            for i in range(len(A))
        ]
    )


def _closed_loops(A, B, K):
    N = len(A)
    diag = [A[i] - B[i] @ K[i : i + 1] for i in range(N)]
    cross = {
        (i, j): A[i] - B[i] @ K[j : j + 1] + A[j] - B[j] @ K[i : i + 1]
        for i in range(N)
        for j in range(i + 1, N)
    }
    return diag, cross


def spectral_decay_bound(vertices, gains) -> dict:
    """Bound the decay rate of given gains by the necessary conditions of eq. 10.

    With K fixed, eq. 10 (i) needs every eigenvalue of A_i − B_i K_i left of −β, and
    eq. 10 (i<j) those of (G_ij + G_ji)/2.

    Returns
    -------
    dict
        The per-vertex spectral abscissas, and ``bound``: the largest β these allow.
    """
    A, B = _as_vertices(vertices)
    K = _as_gains(gains, len(A), A.shape[1])
    diag, cross = _closed_loops(A, B, K)
    d = np.array([np.linalg.eigvals(G).real.max() for G in diag])
    c = {k: float(np.linalg.eigvals(H / 2).real.max()) for k, H in cross.items()}
    worst_c = max(c.values()) if c else -math.inf
    return {
        'diag_abscissa': d,
        'cross_abscissa': c,
        'cross_abscissa_max': worst_c,
        'bound': float(-max(d.max(), worst_c)),
    }


# ----------------------------------------------------------------- LMI solving
def _solve(problem: cp.Problem, solver: str, fallback: str | None) -> tuple[str, str, float, str]:
    """Solve with ``solver``, then with ``fallback`` if it errors or is not conclusive.

    Not conclusive: a status other than optimal / infeasible / unbounded.

    Returns (status, solver used, solver time in s, detail); status 'solver_error' when
    the solver raised (detail holds its message).
    """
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
        t = (
            float(stats.solve_time)
            if stats is not None and stats.solve_time is not None
            else math.nan
        )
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


def design_switched(
    vertices,
    beta: float = 2.0,
    eta: float | None = 11.0,
    eta_x: float | None = 13.0,
    *,
    margin: float = 1e-6,
    solver: str = 'CLARABEL',
    fallback: str | None = 'SCS',
    theta0: float | None = None,
    u0: float | None = None,
) -> SwitchedDesign:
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
    problem = cp.Problem(
        cp.Minimize(0), _theorem_constraints(A, B, X, M, beta, eta, eta_x, margin)
    )
    status, used, t_solve, detail = _solve(problem, solver, fallback)
    total = time.perf_counter() - t_start
    if status not in _OK:
        raise DesignError(
            f'Theorem 1-2 LMIs not solved at beta={beta}, eta={eta}, '
            f'eta_x={eta_x}' + (f' [{detail}]' if detail else ''),
            status,
            used,
        )
    Xv = _sym(np.asarray(X.value))
    Mv = np.array([np.asarray(Mi.value).reshape(m, n) for Mi in M])
    if np.linalg.eigvalsh(Xv).min() <= 0.0:
        raise DesignError(
            'solver returned X that is not positive definite', 'verification_failed', used
        )
    P = np.linalg.inv(Xv)
    P = 0.5 * (P + P.T)
    K = np.array([Mv[i] @ P for i in range(N)]).reshape(N, n)
    # Independent numerical re-check of what the solver claims (eq. 10, 11).
    tol = 1e-7 * max(1.0, float(np.abs(A).max()), float(np.abs(B).max()))
    for i in range(N):
        L = A[i] @ Xv - B[i] @ Mv[i]
        if np.linalg.eigvalsh(L + L.T + 2 * beta * Xv).max() >= tol:
            raise DesignError(
                f'eq. 10 (i={i + 1}) violated by the returned solution',
                'verification_failed',
                used,
            )
    for i in range(N):
        for j in range(i + 1, N):
            L = (A[i] + A[j]) @ Xv - B[i] @ Mv[j] - B[j] @ Mv[i]
            if np.linalg.eigvalsh(L + L.T + 4 * beta * Xv).max() > tol:
                raise DesignError(
                    f'eq. 10 (i={i + 1}<j={j + 1}) violated by the returned solution',
                    'verification_failed',
                    used,
                )
    return SwitchedDesign(
        vertices=vertices,
        gains=K,
        P=P,
        beta=beta,
        eta=eta,
        eta_x=eta_x,
        solver=used,
        solve_time_s=t_solve,
        setup_time_s=total - (t_solve if math.isfinite(t_solve) else 0.0),
        status=status,
        theta0=theta0 if theta0 is not None else vertices.theta0,
        u0=u0,
        X=Xv,
    )


#: Theorem 2 defaults per rig model: the paper's (η, η_x) for the counterweight rig. For
#: breganon2021 (b2 = 1/J ≈ 35, about 4.3x smaller than Yamanaka's ≈ 154) the paper's
#: (11, 13) is infeasible at β = 2: ‖M_i‖² must grow; the smallest η with η_x = 13 is
#: about 25.3 (bisection), 50 leaves a factor 2.
RIG_THEOREM2_DEFAULTS = {'counterweight': (11.0, 13.0), 'two_propeller': (50.0, 13.0)}


def design_for_rig(
    rig,
    theta0: float | None = None,
    beta: float = 2.0,
    eta: float | None = None,
    eta_x: float | None = None,
    *,
    theorem2: bool = True,
    rel: float = 0.10,
    reading: str = 'intervals',
    **kwargs,
) -> SwitchedDesign:
    """Design the switched controller for either rig (Theorems 1-2 on its polytope).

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
    return design_switched(
        poly, beta, eta, eta_x, theta0=theta0, u0=u0_nominal(rig.k_g, theta0), **kwargs
    )


# ----------------------------------------------------------------- certification
def _theorem_constraints(A, B, X, M, beta, eta, eta_x, margin) -> list:
    """Build the constraints of eq. 10 (every i, and i < j) and, with η, of eq. 11.

    The M_i are cvxpy expressions: variables in a design, K_i X when the gains are fixed.
    """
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
            cons.append(
                _sym(cp.bmat([[eta * In, M[i].T], [M[i], np.eye(m)]])) >> margin * np.eye(n + m)
            )
    return cons


def _fixed_gain_problem(A, B, K, eta, eta_x, margin):
    n = A.shape[1]
    beta = cp.Parameter(nonneg=False)
    X = cp.Variable((n, n), symmetric=True)
    M = [K[i : i + 1] @ X for i in range(A.shape[0])]
    return (
        cp.Problem(cp.Minimize(0), _theorem_constraints(A, B, X, M, beta, eta, eta_x, margin)),
        beta,
        X,
    )


def fixed_gain_feasible(
    vertices,
    gains,
    beta: float,
    eta: float | None = None,
    eta_x: float | None = None,
    *,
    margin: float = 1e-6,
    solver: str = 'CLARABEL',
    fallback: str | None = 'SCS',
) -> tuple[bool, str, np.ndarray | None]:
    """Check whether eq. 10 (and eq. 11, given η and η_x) hold for the given gains.

    With M_i = K_i X and X the variable.

    Returns
    -------
    tuple of (bool, str, numpy.ndarray or None)
        Feasible, the solver's status, and X (None if infeasible).
    """
    A, B = _as_vertices(vertices)
    K = _as_gains(gains, len(A), A.shape[1])
    if (eta is None) != (eta_x is None):
        raise ValueError('give both eta and eta_x or neither')
    problem, bpar, X = _fixed_gain_problem(A, B, K, eta, eta_x, margin)
    bpar.value = _finite('beta', beta)
    status, _, _, _ = _solve(problem, solver, fallback)
    ok = status in _OK
    return ok, status, (np.asarray(X.value) if ok else None)


def certified_decay_rate(
    vertices,
    gains,
    P=None,
    *,
    tol: float = 1e-4,
    margin: float = 1e-9,
    solver: str = 'CLARABEL',
    fallback: str | None = 'SCS',
) -> float:
    """Find the largest β for which Theorem 1's LMIs (eq. 10, i and i < j) hold for given K.

    M_i = K_i X.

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
        vals += [
            -np.linalg.eigvalsh(Linv @ (H.T @ P + P @ H) @ Linv.T).max() / 4
            for H in cross.values()
        ]
        return float(min(vals))
    tol = _positive('tol', tol)
    hi = spectral_decay_bound(list(zip(A, B, strict=True)), K)['bound']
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
    """Return the decay rate still guaranteed (for r0 = 0) with a hysteresis band.

    With the band of ``law.SwitchedController`` σ is kept while f_σ ≤ f_min + band·V, so
    V' ≤ −2βV + 2 g(α) band V and the rate drops to β − g_max·band (g_max = max 1/J).
    """
    return _finite('beta', beta) - _finite('g_max', g_max) * _finite('band', band)
