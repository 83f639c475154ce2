"""The adaptation QP's closed form (``qp.equality_qp_low_rank``, ``EqualityFirstQP``): the KKT solution of
the full n×n system where no inequality is active, proxsuite's where one is."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control.qp import DenseQP, EqualityFirstQP, equality_qp_low_rank


def _problem(seed, n=88, k=4, m=4):
    """An adaptation-like problem: damping 1e-5..1e-3 (σ-scaled), a rank-k measurement term, m equalities."""
    rng = np.random.default_rng(seed)
    d = 10.0 ** rng.uniform(-5, -3, n)
    W = rng.normal(size=(k, n))
    g = rng.normal(size=n) * 1e-2
    A = rng.normal(size=(m, n))
    return d, W, g, A, np.zeros(m)


def _kkt(d, W, g, A, b):
    H = W.T @ W + np.diag(d)
    n, m = H.shape[0], A.shape[0]
    K = np.block([[H, A.T], [A, np.zeros((m, m))]])
    return np.linalg.solve(K, np.concatenate([-g, b]))[:n]


@pytest.mark.parametrize("seed", range(5))
def test_closed_form_is_the_kkt_solution(seed):
    d, W, g, A, b = _problem(seed)
    z, ref = equality_qp_low_rank(d, W, g, A, b), _kkt(d, W, g, A, b)
    assert np.linalg.norm(z - ref) <= 1e-9 * np.linalg.norm(ref), np.linalg.norm(z - ref) / np.linalg.norm(ref)
    assert np.abs(A @ z).max() < 1e-12 * np.abs(z).max()  # the equalities hold to round-off


def test_inactive_rows_keep_the_closed_form_active_ones_go_to_proxsuite():
    d, W, g, A, b = _problem(7)
    n = d.size
    ref = _kkt(d, W, g, A, b)
    c = np.zeros((1, n))
    c[0, 0] = 1.0
    qp = EqualityFirstQP(n, 4, 1, eps_primal_inf=1e-9)
    # a row the equality-only optimum satisfies: the exact optimum, taken in closed form
    res = qp.solve_low_rank(d, W, g, A, b, C=c, u=np.array([ref[0] + 1.0]))
    assert res.status == "solved" and qp.fast == 1 and np.linalg.norm(res.z - ref) <= 1e-9 * np.linalg.norm(ref)
    # a row it violates: proxsuite's solution, on the row
    res = qp.solve_low_rank(d, W, g, A, b, C=c, u=np.array([ref[0] - 1.0]))
    assert res.status == "solved" and qp.fast == 1 and res.z[0] <= ref[0] - 1.0 + 1e-5, (res.z[0], ref[0])
    # a box bound it violates: proxsuite
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    ub[1] = ref[1] - 0.5
    res = qp.solve_low_rank(d, W, g, A, b, C=c, u=np.array([1e9]), lb=lb, ub=ub)
    assert res.status == "solved" and qp.fast == 1 and res.z[1] <= ub[1] + 1e-5
    plain = DenseQP(n, 4, 1, eps_primal_inf=1e-9).solve(W.T @ W + np.diag(d), g, A=A, b=b, C=c, u=np.array([1e9]),
                                                         lb=lb, ub=ub)
    assert np.allclose(res.z, plain.z, atol=1e-4 * np.abs(plain.z).max())  # the same problem proxsuite solves


def test_singular_equalities_fall_back_to_proxsuite():
    d, W, g, A, b = _problem(3)
    A[1] = A[0]  # rank-deficient equalities: A H⁻¹ Aᵀ singular
    assert equality_qp_low_rank(d, W, g, A, b) is None


def test_solve_from_a_closed_form_computed_earlier():
    """``solve_low_rank_from`` (the adaptation's split update: the closed form a tick before the rows)
    gives ``solve_low_rank``'s result; given None (singular) it goes to proxsuite."""
    d, W, g, A, b = _problem(11)
    n = d.size
    c = np.zeros((1, n))
    c[0, 2] = 1.0
    z_eq = equality_qp_low_rank(d, W, g, A, b)
    for u in (z_eq[2] + 1.0, z_eq[2] - 1.0):  # the row inactive, then active
        one, two = EqualityFirstQP(n, 4, 1), EqualityFirstQP(n, 4, 1)
        a = one.solve_low_rank(d, W, g, A, b, C=c, u=np.array([u]))
        s = two.solve_low_rank_from(z_eq, d, W, g, A, b, C=c, u=np.array([u]))
        assert a.status == s.status == "solved" and one.fast == two.fast
        np.testing.assert_array_equal(a.z, s.z)
    qp = EqualityFirstQP(n, 4, 1)
    res = qp.solve_low_rank_from(None, d, W, g, A, b, C=c, u=np.array([1e9]))
    assert res.status == "solved" and qp.fast == 0 and np.allclose(res.z, z_eq, atol=1e-4 * np.abs(z_eq).max())
