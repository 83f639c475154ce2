r"""Compiled (numba) kernels of the adaptation QP's closed form and of the exact-constraint projection
(formulas: ``qp.equality_qp_low_rank`` and ``adaptive._enforce_exactly``): a few small matrix products
and two small solves, where the numpy versions spent ~50 µs each in call overhead. A singular system
raises ``np.linalg.LinAlgError`` as numpy does.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def eq_low_rank(d, W, g, A, b):
    """argmin ½ zᵀ (diag(d) + WᵀW) z + gᵀz s.t. A z = b (n,): Woodbury in the d-scaled variables, then KKT."""
    n, k, m = d.size, W.shape[0], A.shape[0]
    s = 1.0 / np.sqrt(d)
    V = np.empty((k, n))
    for i in range(k):
        V[i] = W[i] * s
    M = V @ V.T
    for i in range(k):
        M[i, i] += 1.0
    X = np.empty((n, 1 + m))
    X[:, 0] = -g * s
    for j in range(m):
        X[:, 1 + j] = A[j] * s
    X = X - V.T @ np.linalg.solve(M, V @ X)
    for i in range(n):
        X[i] *= s[i]
    z0 = np.ascontiguousarray(X[:, 0])
    Y = np.ascontiguousarray(X[:, 1:])
    lam = np.linalg.solve(A @ Y, A @ z0 - b)
    return z0 - Y @ lam


@njit(cache=True)
def null_space_part(N, X):
    """``Nᵀ (N Nᵀ)⁻¹ N X`` (n, r): the part of each column of ``X`` (n, r) in the row space of ``N`` (m, n)."""
    return N.T @ np.linalg.solve(N @ N.T, N @ X)
