"""Task QP behaviour (mink/pink style): zero task, at target, error decreases, limits respected."""

import numpy as np
import pytest

from controller.control.constraints import default_constraints
from controller.control.qp import DenseQP
from controller.control.scenario import initial_configuration
from controller.control.task import TaskController, TaskGains, TaskTarget, rotation_error
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform
from controller.sim.platform import SimPlatform

P = make_platform()
Q0 = initial_configuration(P, P.a_nominal, [0.04, 0.0, 0.12])


def _hold_target(m, dt1=None):
    dt1 = np.zeros(3) if dt1 is None else dt1
    return TaskTarget(m.translation(0) + dt1, m.pose(0)[:4], np.zeros(3), m.translation(1), np.zeros(3))


def test_task_at_target_gives_zero_velocity():
    ctrl = TaskController(P, default_constraints(P))
    m = evaluate_model(P, Q0, P.a_nominal)
    res = ctrl.step(m, _hold_target(m))
    assert res.status == "solved"
    assert np.abs(res.q_dot).max() < 1e-6


def test_no_constraints_no_task_error_is_zero_velocity():
    ctrl = TaskController(P, [])
    m = evaluate_model(P, Q0, P.a_nominal)
    assert np.abs(ctrl.step(m, _hold_target(m)).q_dot).max() < 1e-9


def test_error_decreases_and_constraints_hold_along_a_run():
    cons = default_constraints(P)
    ctrl = TaskController(P, cons)
    sim = SimPlatform(P, P.a_nominal, Q0)
    m0 = evaluate_model(P, Q0, P.a_nominal)
    goal = m0.translation(0) + np.array([0.01, -0.005, 0.003])
    target = TaskTarget(goal, m0.pose(0)[:4], np.zeros(3), m0.translation(1), np.zeros(3))
    errors = []
    for _ in range(400):
        m = evaluate_model(P, sim.q, P.a_nominal)
        res = ctrl.step(m, target)
        assert res.status == "solved"
        assert np.all(np.abs(res.q_dot) <= P.q_dot_max + 1e-12)
        for r in ctrl.last_rows:
            assert r.h.min() >= -1e-4, r.family
        errors.append(np.linalg.norm(m.translation(0) - goal))
        sim.step(res.q_dot, 0.004)
    errors = np.array(errors)
    assert errors[-1] < 0.05 * errors[0]
    assert np.all(np.diff(errors[:100]) < 1e-9)  # monotone while far from the goal


def test_rotation_error_switches_sign_with_the_double_cover():
    r = np.array([np.cos(0.1), np.sin(0.1), 0, 0])
    assert np.allclose(rotation_error(r, r), 0)
    assert np.allclose(rotation_error(r, -r), 0)


def test_qp_failure_gives_zero_velocity_never_nan():
    ctrl = TaskController(P, default_constraints(P))
    m = evaluate_model(P, Q0, P.a_nominal)
    bad = TaskTarget(np.array([np.nan, 0, 0]), m.pose(0)[:4], np.zeros(3), m.translation(1), np.zeros(3))
    res = ctrl.step(m, bad)
    assert res.status == "failed"
    assert np.all(res.q_dot == 0)


def test_infeasible_qp_reports_failure():
    qp = DenseQP(2, 0, 2)
    res = qp.solve(np.eye(2), np.zeros(2), C=np.array([[1.0, 0], [-1.0, 0]]), u=np.array([-1.0, -1.0]))
    assert res.status == "failed" and np.all(res.z == 0)


def test_warm_start_matches_cold_solve():
    rng = np.random.default_rng(0)
    M = rng.normal(size=(16, 16))
    H, g, C, u = M.T @ M + np.eye(16), rng.normal(size=16), rng.normal(size=(10, 16)), rng.uniform(0, 1, 10)
    warm = DenseQP(16, 0, 10)
    for _ in range(5):
        z_warm = warm.solve(H, g, C=C, u=u).z
    z_cold = DenseQP(16, 0, 10).solve(H, g, C=C, u=u).z
    assert np.allclose(z_warm, z_cold, atol=1e-5)


def test_gains_are_validated():
    with pytest.raises(ValueError, match="alpha"):
        TaskGains(alpha=2)
    with pytest.raises(ValueError, match="eta_q"):
        TaskGains(eta_q=-1)


def test_compiled_objective_matches_the_papers_cost_written_out():
    """H, g from the kernel equal the cost of the module docstring, assembled with numpy."""
    from controller.kinematics import dq

    rng = np.random.default_rng(3)
    G = TaskGains()
    ctrl = TaskController(P, [], G)
    for _ in range(5):
        m = evaluate_model(P, Q0 + 0.05 * rng.standard_normal(16), P.a_nominal)
        r_d = m.pose(0)[:4] + 0.1 * rng.standard_normal(4)
        r_d /= np.linalg.norm(r_d)
        tg = TaskTarget(m.translation(0) + 0.01 * rng.standard_normal(3), r_d, 0.01 * rng.standard_normal(3),
                        m.translation(1) + 0.01 * rng.standard_normal(3), 0.01 * rng.standard_normal(3))
        H, g = ctrl.objective(m, tg)
        t1, J1, _ = m.effector_point(0)
        t2, J2, _ = m.effector_point(1)
        J1, J2 = J1[:, :8], J2[:, 8:]
        N_r = dq.haminus4(r_d) @ dq.C4 @ m.kin[0].J_x[:4]
        e_t1 = G.eta_q * (t1 - tg.t1) - tg.t1_dot
        e_r = G.eta_q * rotation_error(m.pose(0)[:4], r_d)
        e_t2 = G.eta_q * (t2 - tg.t2) - tg.t2_dot
        w1, wr, w2, lam2 = G.beta * G.alpha, G.beta * (1 - G.alpha), 1 - G.beta, G.damping**2
        H_ref = np.zeros((16, 16))
        H_ref[:8, :8] = w1 * J1.T @ J1 + wr * N_r.T @ N_r + G.beta * lam2 * np.eye(8)
        H_ref[8:, 8:] = w2 * (J2.T @ J2 + lam2 * np.eye(8))
        g_ref = np.concatenate([w1 * J1.T @ e_t1 + wr * N_r.T @ e_r, w2 * J2.T @ e_t2])
        assert np.allclose(H, 2 * H_ref, rtol=1e-12, atol=1e-15)
        assert np.allclose(g, 2 * g_ref, rtol=1e-12, atol=1e-15)


class _Demand:
    """One VFI row on joint 0 that asks for ``-J q̇ ≤ eta h`` with a violated distance ``h < 0``."""

    n_rows = 1

    def __init__(self, h: float, eta: float = 1.0):
        self.h, self.eta = h, eta

    def rows(self, model):
        from controller.control.constraints.base import VFIRows

        J = np.zeros((1, 16))
        J[0, 0] = 1.0
        return VFIRows("test", np.array([self.h]), J, np.zeros((1, 88)), np.array([self.eta]))


def test_an_infeasible_recovery_demand_holds_the_violated_row_instead_of_failing():
    """A violated row whose recovery needs more than the velocity cap: the first solve fails, the retry
    holds that row (J q̇ ≥ 0) and solves; a feasible demand never retries."""
    m = evaluate_model(P, Q0, P.a_nominal)
    ctrl = TaskController(P, [*default_constraints(P), _Demand(-100.0)])  # q̇_0 ≥ 100: over any cap
    cap = ctrl.ub[0]
    assert cap < 100.0
    res = ctrl.step(m, _hold_target(m, np.array([-1e-3, 0.0, 0.0])))
    assert res.status == "solved" and ctrl.retries == 1 and ctrl.relaxed == 1 and res.relaxed
    assert res.q_dot[0] >= -1e-6  # the violated row is held: joint 0 does not move further in
    assert np.all(res.q_dot <= ctrl.ub + 1e-9) and np.all(res.q_dot >= ctrl.lb - 1e-9)
    ok = TaskController(P, [*default_constraints(P), _Demand(-0.1 * cap)])  # recoverable within the cap
    res = ok.step(m, _hold_target(m))
    assert res.status == "solved" and ok.retries == 0 and not res.relaxed and res.q_dot[0] >= 0.1 * cap - 1e-6


def test_the_loop_warns_once_while_the_task_qp_holds_a_violated_row(tmp_path):
    """The relaxed retry reaches the operator: a ``qp_relaxed`` warning when it starts, none while it goes
    on, another after it stopped and started again; the loop keeps commanding (no fault)."""
    from controller.sim.world import SimWorld
    from tests.controller.test_safe_start import make_loop

    loop = make_loop(SimWorld(0, "typical"), tmp_path)
    loop.record = None
    ctrl = loop.core.ctrl
    plain = ctrl.task
    demand = _Demand(-100.0)  # q̇_0 ≥ 100: over any cap
    ctrl.task = TaskController(plain.platform, [*plain.constraints, demand])
    for _ in range(5):
        loop.step()
    demand.h = 0.05  # satisfied: the normal solve
    for _ in range(5):
        loop.step()
    demand.h = -100.0
    loop.step()
    relaxed = [e for e in loop.events if e.kind == "qp_relaxed"]
    assert len(relaxed) == 2 and all(e.level == "warning" for e in relaxed), [(e.kind, e.message) for e in loop.events]
    assert ctrl.task.relaxed == 6 and not [e for e in loop.events if e.level == "fault"]
    loop.close()
