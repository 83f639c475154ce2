r"""Compiled (numba) kernels of the adaptation QP's closed form, of the exact-constraint projection
(formulas: ``qp.equality_qp_low_rank`` and ``adaptation_update.enforce_exactly``) and of the task QP's working-set
solve (``qp.ActiveSetQP``): a few small matrix products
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
def _cholesky_solve(Lc, g):
    """``−H⁻¹g`` (n,) from the lower Cholesky factor ``Lc`` of ``H``."""
    n = g.size
    y, z = np.empty(n), np.empty(n)
    for i in range(n):  # Lc y = −g
        s = -g[i]
        for k in range(i):
            s -= Lc[i, k] * y[k]
        y[i] = s / Lc[i, i]
    for i in range(n - 1, -1, -1):  # Lcᵀ z = y
        s = y[i]
        for k in range(i + 1, n):
            s -= Lc[k, i] * z[k]
        z[i] = s / Lc[i, i]
    return z


@njit(cache=True)
def _kkt_on(H, g, C, u, lb, ub, bound, rows):
    """Solve ``min ½zᵀHz + gᵀz`` with ``z_i`` at its bound where ``bound[i]`` is +1 (ub) or −1 (lb) and
    rows ``rows`` of ``C z ≤ u`` as equalities. Returns (z, λ over ``rows``, ∇ = Hz + g + C_rowsᵀλ)."""
    n = g.size
    z = np.zeros(n)
    free = np.flatnonzero(bound == 0)
    for i in range(n):
        if bound[i] > 0:
            z[i] = ub[i]
        elif bound[i] < 0:
            z[i] = lb[i]
    nf, na = free.size, rows.size
    K = np.zeros((nf + na, nf + na))
    rhs = np.zeros(nf + na)
    for a in range(nf):
        i = free[a]
        s = -g[i]
        for j in range(n):
            if bound[j] != 0:
                s -= H[i, j] * z[j]
        rhs[a] = s
        for b in range(nf):
            K[a, b] = H[i, free[b]]
        for r in range(na):
            K[a, nf + r] = C[rows[r], i]
    for r in range(na):
        s = u[rows[r]]
        for j in range(n):
            if bound[j] != 0:
                s -= C[rows[r], j] * z[j]
        rhs[nf + r] = s
        for b in range(nf):
            K[nf + r, b] = C[rows[r], free[b]]
    x = np.linalg.solve(K, rhs)
    for a in range(nf):
        z[free[a]] = x[a]
    lam = x[nf:].copy()
    grad = H @ z + g
    for r in range(na):
        for j in range(n):
            grad[j] += C[rows[r], j] * lam[r]
    return z, lam, grad


@njit(cache=True)
def active_set_qp(H, g, C, u, lb, ub, tol, max_changes):
    """``min ½zᵀHz + gᵀz`` s.t. ``C z ≤ u``, ``lb ≤ z ≤ ub`` (``H`` positive definite) by a working set:
    start with none (the unconstrained ``−H⁻¹g``); drop the member with the most negative multiplier,
    else add the most violated row or bound, else stop (the KKT conditions hold within ``tol``: the exact
    optimum). Returns (z (n,), True, changes), or (z, False, changes) after ``max_changes`` changes, a
    singular system or a shape mismatch (the caller then uses a general solver)."""
    n, m = g.size, C.shape[0]
    if H.shape[0] != n or H.shape[1] != n or C.shape[1] != n or u.size != m or lb.size != n or ub.size != n:
        return np.zeros(n), False, 0
    try:
        Lc = np.linalg.cholesky(H)  # positive definite, or a general solver's problem
    except Exception:  # noqa: BLE001 — numba raises LinAlgError
        return np.zeros(n), False, 0
    bound = np.zeros(n, np.int64)
    in_set = np.zeros(m, np.bool_)
    z = _cholesky_solve(Lc, g)
    lam, grad = np.zeros(0), np.zeros(n)  # the empty set: no multiplier to check
    for changes in range(max_changes + 1):
        rows = np.flatnonzero(in_set)
        if changes:
            try:
                z, lam, grad = _kkt_on(H, g, C, u, lb, ub, bound, rows)
            except Exception:  # noqa: BLE001 — singular: a degenerate working set
                return z, False, changes
        if not np.isfinite(z.sum()):
            return z, False, changes
        worst, kind, idx = -tol, 0, -1  # the most negative multiplier: λ_r, and μ = ∓∇_i at a bound
        for r in range(rows.size):
            if lam[r] < worst:
                worst, kind, idx = lam[r], 1, rows[r]
        for i in range(n):
            mu = -grad[i] if bound[i] > 0 else (grad[i] if bound[i] < 0 else 0.0)
            if mu < worst:
                worst, kind, idx = mu, 2, i
        if kind == 1:
            in_set[idx] = False
            continue
        if kind == 2:
            bound[idx] = 0
            continue
        worst, kind, idx = tol, 0, -1  # the most violated row or bound
        for k in range(m):
            if not in_set[k]:
                s = -u[k]
                for j in range(n):
                    s += C[k, j] * z[j]
                if s > worst:
                    worst, kind, idx = s, 1, k
        for i in range(n):
            if bound[i] == 0:
                if z[i] - ub[i] > worst:
                    worst, kind, idx = z[i] - ub[i], 2, i
                if lb[i] - z[i] > worst:
                    worst, kind, idx = lb[i] - z[i], 3, i
        if kind == 0:
            return z, True, changes
        if kind == 1:
            in_set[idx] = True
        else:
            bound[idx] = 1 if kind == 2 else -1
    return z, False, max_changes
