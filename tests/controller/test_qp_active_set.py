"""The task QP's working-set solve (``qp.ActiveSetQP``): ``−H⁻¹g`` where no row or bound is active, the
exact constrained optimum where some are (also in the cost's flat directions, where proxsuite stops
early), proxsuite where the working set gives up, and proxsuite's own errors for bad input."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control.constraints import default_constraints
from controller.control.qp import ActiveSetQP, DenseQP
from controller.control.scenario import initial_configuration
from controller.control.task import TaskController, TaskTarget
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform


def _problem(seed, n=16, m=12, flat=1e-7):
    """A task-like cost: eigenvalues from ``flat`` to ≈ 2 (R2's damping against R1's task)."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    H = Q @ np.diag(np.geomspace(flat, 2.0, n)) @ Q.T
    return H, rng.normal(size=n) * 1e-3, rng.normal(size=(m, n)), np.ones(m)


def _kkt_holds(H, g, C, u, lb, ub, z, tol=1e-7):
    """Feasible, and ∇ = −Cᵀλ − μ with λ, μ ≥ 0 on the active rows and bounds (least squares)."""
    assert np.all(C @ z <= u + tol) and np.all(z <= ub + tol) and np.all(z >= lb - tol)
    act = np.flatnonzero(C @ z >= u - tol)
    at_ub, at_lb = np.flatnonzero(z >= ub - tol), np.flatnonzero(z <= lb + tol)
    G = np.hstack([C[act].T, np.eye(z.size)[:, at_ub], -np.eye(z.size)[:, at_lb]])
    grad = H @ z + g
    mult = np.linalg.lstsq(G, -grad, rcond=None)[0] if G.shape[1] else np.zeros(0)
    assert np.abs(G @ mult + grad).max() < 1e-9 * max(1.0, np.abs(g).max() * 1e3), np.abs(G @ mult + grad).max()
    assert np.all(mult >= -1e-9), mult


@pytest.mark.parametrize("seed", range(4))
def test_no_active_row_gives_the_exact_unconstrained_optimum(seed):
    H, g, C, u = _problem(seed)
    z_ref = np.linalg.solve(H, -g)
    u = np.abs(C @ z_ref) + 1.0  # every row inactive
    lb, ub = -np.abs(z_ref) - 1.0, np.abs(z_ref) + 1.0
    qp = ActiveSetQP(16, 12)
    res = qp.solve(H, g, C=C, u=u, lb=lb, ub=ub)
    assert res.status == "solved" and qp.fast == 1 and qp.constrained == 0 and qp.solves == 1
    assert np.linalg.norm(res.z - z_ref) <= 1e-6 * np.linalg.norm(z_ref)  # cond(H) = 2e7
    # proxsuite alone stops on its residuals: far from the optimum in the flat directions
    plain = DenseQP(16, 0, 12).solve(H, g, C=C, u=u, lb=lb, ub=ub)
    gap = np.linalg.norm(plain.z - z_ref) / np.linalg.norm(z_ref)
    assert gap > 1e3 * np.linalg.norm(res.z - z_ref) / np.linalg.norm(z_ref), gap


@pytest.mark.parametrize("seed", range(8))
def test_active_rows_and_bounds_give_the_kkt_point(seed):
    """Rows and bounds cut through the unconstrained optimum: the working set's answer satisfies the KKT
    conditions and equals a tight proxsuite solve on a well-conditioned cost."""
    H, g, C, u = _problem(seed, flat=1e-2)
    z0 = np.linalg.solve(H, -g)
    rng = np.random.default_rng(100 + seed)
    u = C @ z0 + rng.uniform(-0.5, 1.0, 12) * np.abs(C @ z0).max()  # some rows violated by z0
    lb, ub = np.full(16, -np.inf), np.full(16, np.inf)
    k = rng.integers(0, 16, 3)
    ub[k] = z0[k] - 0.1 * np.abs(z0).max()  # three bounds violated by z0
    qp = ActiveSetQP(16, 12)
    res = qp.solve(H, g, C=C, u=u, lb=lb, ub=ub)
    assert res.status == "solved" and qp.fast == 1 and qp.constrained == 1
    _kkt_holds(H, g, C, u, lb, ub, res.z)
    tight = DenseQP(16, 0, 12, eps_abs=1e-12, max_iter=100000).solve(H, g, C=C, u=u, lb=lb, ub=ub)
    assert np.abs(res.z - tight.z).max() < 1e-7 * np.abs(tight.z).max()


def test_giving_up_goes_to_proxsuite():
    H, g, C, u = _problem(5, flat=1e-2)
    z0 = np.linalg.solve(H, -g)
    u = np.abs(C @ z0) + 1.0
    u[3] = C[3] @ z0 - 1e-3  # one row active at the optimum
    qp = ActiveSetQP(16, 12, max_changes=0)  # no change allowed: proxsuite
    res = qp.solve(H, g, C=C, u=u)
    assert res.status == "solved" and qp.fast == 0 and qp.solves == 1
    assert abs(C[3] @ res.z - u[3]) < 1e-4  # proxsuite's solution, on the row
    infeasible = ActiveSetQP(2, 2).solve(np.eye(2), np.zeros(2), C=np.array([[1.0, 0], [-1.0, 0]]),
                                         u=np.array([-1.0, -1.0]))
    assert infeasible.status == "failed" and np.all(infeasible.z == 0)


def test_bad_input_is_reported_as_before():
    H, g, C, u = _problem(1)
    qp = ActiveSetQP(16, 12)
    with pytest.raises(ValueError, match=r"C \(12, 16\)"):
        qp.solve(H, g, C=C[:, :8], u=u)
    res = qp.solve(H, np.full(16, np.nan), C=C, u=u)
    assert res.status == "failed" and np.all(res.z == 0)
    qp.solve(-np.eye(16), g, C=C, u=u)  # not positive definite: proxsuite decides, never the working set
    assert qp.fast == 0


def test_the_task_controller_takes_the_closed_form_away_from_its_constraints():
    P = make_platform()
    m = evaluate_model(P, initial_configuration(P, P.a_nominal, [0.04, 0.0, 0.12]), P.a_nominal)
    ctrl = TaskController(P, default_constraints(P))
    target = TaskTarget(m.translation(0) + np.array([1e-3, 0.0, 0.0]), m.pose(0)[:4], np.zeros(3), m.translation(1),
                        np.zeros(3))
    res = ctrl.step(m, target)
    H, g = ctrl.objective(m, target)
    assert res.status == "solved" and ctrl.qp.fast == 1 and ctrl.qp.constrained == 0
    assert np.allclose(res.q_dot, np.linalg.solve(H, -g), rtol=0, atol=1e-9)
    assert np.abs(res.q_dot).max() > 1e-3  # it moves
    far = TaskTarget(m.translation(0) + np.array([0.05, 0.0, 0.0]), m.pose(0)[:4], np.zeros(3), m.translation(1),
                     np.zeros(3))  # 5 cm away: the velocity caps bind
    res = ctrl.step(m, far)
    assert res.status == "solved" and ctrl.qp.constrained == 1
    assert np.any(np.abs(res.q_dot) >= ctrl.ub - 1e-12)
