"""Checks of given gains and a given Lyapunov matrix P.

Shared by the LMI certificates and the switching law; the vertices are checked in
:mod:`.polytope`.
"""

from __future__ import annotations

import numpy as np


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
