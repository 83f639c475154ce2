"""The task QP's closed form (``qp.UnconstrainedFirstQP``): ``−H⁻¹g`` where no row or box is active
(the exact optimum, also in the cost's flat directions where proxsuite stops early), proxsuite's
solution where one is, and proxsuite's own errors for bad shapes."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control.constraints import default_constraints
from controller.control.qp import DenseQP, UnconstrainedFirstQP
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


@pytest.mark.parametrize("seed", range(4))
def test_no_active_row_gives_the_exact_unconstrained_optimum(seed):
    H, g, C, u = _problem(seed)
    z_ref = np.linalg.solve(H, -g)
    u = np.abs(C @ z_ref) + 1.0  # every row inactive
    lb, ub = -np.abs(z_ref) - 1.0, np.abs(z_ref) + 1.0
    qp = UnconstrainedFirstQP(16, 12)
    res = qp.solve(H, g, C=C, u=u, lb=lb, ub=ub)
    assert res.status == "solved" and qp.fast == 1 and qp.solves == 1
    assert np.linalg.norm(res.z - z_ref) <= 1e-6 * np.linalg.norm(z_ref)  # cond(H) = 2e7
    # proxsuite alone stops on its residuals: far from the optimum in the flat directions
    plain = DenseQP(16, 0, 12).solve(H, g, C=C, u=u, lb=lb, ub=ub)
    gap = np.linalg.norm(plain.z - z_ref) / np.linalg.norm(z_ref)
    assert gap > 1e3 * np.linalg.norm(res.z - z_ref) / np.linalg.norm(z_ref), gap


def test_an_active_row_or_box_goes_to_proxsuite():
    H, g, C, u = _problem(5, flat=1e-2)
    z_ref = np.linalg.solve(H, -g)
    qp = UnconstrainedFirstQP(16, 12)
    u = np.abs(C @ z_ref) + 1.0
    u[3] = C[3] @ z_ref - 1e-3  # violated by the unconstrained optimum
    res = qp.solve(H, g, C=C, u=u)
    assert res.status == "solved" and qp.fast == 0 and qp.solves == 1
    assert C[3] @ res.z <= u[3] + 1e-5 and abs(C[3] @ res.z - u[3]) < 1e-4  # on the row
    ub = np.full(16, np.inf)
    ub[0] = z_ref[0] - 1e-3
    res = qp.solve(H, g, C=C, u=np.abs(C @ z_ref) + 1.0, lb=np.full(16, -np.inf), ub=ub)
    assert res.status == "solved" and qp.fast == 0 and res.z[0] <= ub[0] + 1e-5


def test_bad_input_is_reported_as_before():
    H, g, C, u = _problem(1)
    qp = UnconstrainedFirstQP(16, 12)
    with pytest.raises(ValueError, match=r"C \(12, 16\)"):
        qp.solve(H, g, C=C[:, :8], u=u)
    res = qp.solve(H, np.full(16, np.nan), C=C, u=u)
    assert res.status == "failed" and np.all(res.z == 0)
    res = qp.solve(-np.eye(16), g, C=C, u=u)  # not positive definite: proxsuite decides, never the closed form
    assert qp.fast == 0


def test_the_task_controller_takes_the_closed_form_away_from_its_constraints():
    P = make_platform()
    m = evaluate_model(P, initial_configuration(P, P.a_nominal, [0.04, 0.0, 0.12]), P.a_nominal)
    ctrl = TaskController(P, default_constraints(P))
    target = TaskTarget(m.translation(0) + np.array([1e-3, 0.0, 0.0]), m.pose(0)[:4], np.zeros(3), m.translation(1),
                        np.zeros(3))
    res = ctrl.step(m, target)
    H, g = ctrl.objective(m, target)
    assert res.status == "solved" and ctrl.qp.fast == 1
    assert np.allclose(res.q_dot, np.linalg.solve(H, -g), rtol=0, atol=1e-9)
    assert np.abs(res.q_dot).max() > 1e-3  # it moves
