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


@njit(cache=True)
def unconstrained_if_feasible(H, g, C, u, lb, ub, tol):
    """``z = −H⁻¹g`` (n,) and whether it satisfies ``C z ≤ u + tol`` and ``lb − tol ≤ z ≤ ub + tol``
    (``H`` (n, n) positive definite, Cholesky; False when it is not, z is not finite or a shape differs)."""
    n = g.size
    z = np.zeros(n)
    if H.shape[0] != n or H.shape[1] != n or C.shape[1] != n or u.size != C.shape[0] or lb.size != n or ub.size != n:
        return z, False  # the caller's solver reports the shapes
    try:
        Lc = np.linalg.cholesky(H)
    except Exception:  # noqa: BLE001 — numba raises LinAlgError, not positive definite
        return z, False
    y = np.empty(n)
    for i in range(n):  # L y = −g
        s = -g[i]
        for k in range(i):
            s -= Lc[i, k] * y[k]
        y[i] = s / Lc[i, i]
    for i in range(n - 1, -1, -1):  # Lᵀ z = y
        s = y[i]
        for k in range(i + 1, n):
            s -= Lc[k, i] * z[k]
        z[i] = s / Lc[i, i]
    for i in range(n):
        if not (lb[i] - tol <= z[i] <= ub[i] + tol):  # also False for NaN
            return z, False
    for r in range(C.shape[0]):
        s = 0.0
        for k in range(n):
            s += C[r, k] * z[k]
        if not s <= u[r] + tol:
            return z, False
    return z, True
