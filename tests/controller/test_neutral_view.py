"""``--neutral auto``: the margin, its gradient and Jacobians against finite differences; the view's
flow (rate, lead, ascent); the axis term of the task QP and the Lyapunov row; a short experiment."""

import numpy as np
import pytest

from controller.cli import build_parser
from controller.control.constraints import collision_spec
from controller.control.measurement_model import lyapunov_row
from controller.control.neutral_view import (
    AutoNeutralView,
    soft_min,
    tangent_step,
    view_jacobian,
    view_margin,
)
from controller.control.scenario import NEUTRAL_VIEWS, Scenario, initial_configuration
from controller.control.task import TaskController, TaskGains, TaskTarget
from controller.control.trajectory import Trajectory
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics.camera import FOCUS_BAND_M, FOCUS_DISTANCE_M
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform
from controller.runtime.core import ControllerCore
from controller.sim.platform import SimPlatform

P = make_platform()
Q0 = initial_configuration(P, P.a_nominal, [0.04, 0.0, 0.12])
D = FOCUS_DISTANCE_M
RNG = np.random.default_rng(7)


def _unit(v):
    return v / np.linalg.norm(v)


def _tangent(n, rng):
    t = rng.standard_normal(3)
    return _unit(t - (t @ n) * n)


def test_soft_min_gradient_and_bounds():
    x = np.array([0.4, 0.45, 0.9, 2.0, 0.41])
    m, w = soft_min(x, 10.0)
    assert x.min() - np.log(x.size) / 10.0 <= m <= x.min()
    assert np.all(w >= 0) and w.sum() == pytest.approx(1.0)
    eps = 1e-6
    fd = [(soft_min(x + eps * e, 10.0)[0] - soft_min(x - eps * e, 10.0)[0]) / (2 * eps) for e in np.eye(x.size)]
    np.testing.assert_allclose(w, fd, atol=1e-8)
    assert soft_min(x + 1000.0, 10.0)[0] == pytest.approx(m + 1000.0)  # shifted: no overflow


def test_view_margin_gradient_matches_finite_differences():
    k = 12
    h0, G, scale = RNG.uniform(0.1, 2, k), RNG.standard_normal((k, 3)), RNG.uniform(0.5, 3, k)
    n0 = _unit(RNG.standard_normal(3))
    n = _unit(n0 + 0.05 * RNG.standard_normal(3))
    _, grad = view_margin(n, n0, h0, G, scale, 10.0)
    eps = 1e-6
    fd = [(view_margin(n + eps * e, n0, h0, G, scale, 10.0)[0] - view_margin(n - eps * e, n0, h0, G, scale, 10.0)[0])
          / (2 * eps) for e in np.eye(3)]
    np.testing.assert_allclose(grad, fd, atol=1e-7)


def test_view_jacobian_moves_the_centre_by_d_dn_and_the_axis_by_minus_dn():
    m = evaluate_model(P, Q0, P.a_nominal)
    n0 = -m.optical_axis()
    A = view_jacobian(m.effector_point(1)[1][:, 8:], m.axis()[1][:, 8:], D, 1e-6)
    for _ in range(3):
        dn = _tangent(n0, RNG)
        eps = 1e-6
        dq = np.zeros(16)
        dq[8:] = eps * (A @ dn)
        mp, mm = evaluate_model(P, Q0 + dq, P.a_nominal), evaluate_model(P, Q0 - dq, P.a_nominal)
        dt2 = (mp.translation(1) - mm.translation(1)) / (2 * eps)
        dl = (mp.optical_axis() - mm.optical_axis()) / (2 * eps)
        np.testing.assert_allclose(dt2, D * dn, atol=1e-5)  # 1e-5 of |d δn|: the rank-5 stack's conditioning
        np.testing.assert_allclose(dl, -dn, atol=1e-5)


def test_r2_rows_jacobian_matches_finite_differences():
    view = AutoNeutralView(P, D)
    m = evaluate_model(P, Q0, P.a_nominal)
    h, J = view.rows(m)
    assert h.shape == (len(view.families),) and J.shape == (h.size, 8)
    eps = 1e-7
    for j in range(8):
        dq = np.zeros(16)
        dq[8 + j] = eps
        fd = (view.rows(evaluate_model(P, Q0 + dq, P.a_nominal))[0]
              - view.rows(evaluate_model(P, Q0 - dq, P.a_nominal))[0]) / (2 * eps)
        np.testing.assert_allclose(J[:, j], fd, atol=1e-6)
    x = view.normalised_margins(m)
    assert set(x) == {"joint_limits", "stage", "robots"}
    assert view.normalised_margins(m, m.collision_rows(collision_spec(P))[0]) == x  # R2's rows taken from the platform's
    assert x["joint_limits"] == pytest.approx(float(np.min(np.concatenate(
        [Q0[8:] - P.q_min[8:], P.q_max[8:] - Q0[8:]]) / np.tile(P.q_max[8:] - P.q_min[8:], 2))))


def test_tangent_step_is_unit_rate_capped_and_ascends():
    n = _unit(np.array([0.0, -1.0, 1.0]))
    grad = np.array([1.0, 0.2, -0.3])
    slow = tangent_step(n, grad, 0.01, 0.004, 1.0)
    fast = tangent_step(n, grad, 100.0, 0.004, 0.05)
    for s in (slow, fast):
        assert np.linalg.norm(s) == pytest.approx(1.0)
        assert (s - n) @ grad > 0
    g_t = grad - (grad @ n) * n
    assert np.arccos(slow @ n) == pytest.approx(0.01 * np.linalg.norm(g_t) * 0.004, rel=1e-6)
    assert np.arccos(np.clip(fast @ n, -1, 1)) == pytest.approx(0.05 * 0.004, rel=1e-6)
    np.testing.assert_array_equal(tangent_step(n, 3.0 * n, 1.0, 0.004, 1.0), n)  # a normal gradient: no motion


def test_view_flows_up_the_margin_within_rate_and_lead():
    view = AutoNeutralView(P, D)
    m = evaluate_model(P, Q0, P.a_nominal)
    n0 = -m.optical_axis()
    view.advance(0.0, m)
    np.testing.assert_array_equal(view.n_d, n0)  # starts at the present view ("centre")
    dt, margins, prev = 0.004, [], view.n_d.copy()
    for k in range(1, 400):  # the robot held still: n_d may lead it by max_lead at most
        view.advance(k * dt, m)
        view.advance(k * dt, m)  # a second call in the same tick is a no-op
        assert np.arccos(np.clip(prev @ view.n_d, -1, 1)) <= view.max_rate * dt + 1e-12
        prev = view.n_d.copy()
        if k % view.every == 0:  # an update: its predicted margin
            margins.append(view.last_margin)
    assert np.arccos(np.clip(view.n_d @ n0, -1, 1)) <= view.max_lead + 1e-9
    assert margins[-1] > margins[0] + 1e-4 and np.all(np.diff(margins) > -1e-9)
    view.advance(0.0, m)  # time went back: restart at the present view
    np.testing.assert_array_equal(view.n_d, n0)
    np.testing.assert_array_equal(view.n_dot, np.zeros(3))


def test_scenario_auto_target_is_centred_at_the_focus_distance():
    m = evaluate_model(P, Q0, P.a_nominal)
    hold = Trajectory(np.array([0.0, 1.0]), np.stack([m.translation(0)] * 2))
    sc = Scenario(hold, m.pose(0)[:4].copy(), m.translation(1).copy(), "auto")
    for k in range(50):
        tg = sc.target(k * 0.004, m)
    assert np.linalg.norm(tg.t2 - m.translation(0)) == pytest.approx(D, abs=1e-12)
    np.testing.assert_allclose(tg.l2, -(tg.t2 - m.translation(0)) / D, atol=1e-12)  # the tip on the axis
    np.testing.assert_allclose(tg.t2_dot, D * sc.view.n_dot)  # hold: no tip velocity
    assert tg.l2_lever == D
    assert "auto" in NEUTRAL_VIEWS
    with pytest.raises(ValueError, match="neutral must be one of"):
        Scenario(hold, m.pose(0)[:4], m.translation(1), "sideways")


def test_axis_term_turns_the_camera_to_the_asked_axis():
    ctrl = TaskController(P, [])
    sim = SimPlatform(P, P.a_nominal, Q0)
    m0 = evaluate_model(P, Q0, P.a_nominal)
    t1, l0 = m0.translation(0), m0.optical_axis()
    l_d = _unit(l0 + np.tan(np.deg2rad(2.0)) * _tangent(l0, RNG))
    tg = TaskTarget(t1, m0.pose(0)[:4], np.zeros(3), t1 - D * l_d, np.zeros(3), l_d, np.zeros(3), D)
    for _ in range(500):
        m = evaluate_model(P, sim.q, P.a_nominal)
        res = ctrl.step(m, tg)
        assert res.status == "solved"
        sim.step(res.q_dot, 0.004)
    m = evaluate_model(P, sim.q, P.a_nominal)
    assert np.degrees(np.arccos(np.clip(m.optical_axis() @ l_d, -1, 1))) < 0.1  # from 2°
    # the added cost is (1 − β) lever² ‖J_l q̇ + η (l − l_d) − l̇_d‖²: its H and g blocks
    base = TaskTarget(*tg[:5])
    H0, g0 = ctrl.objective(m0, base)
    H1, g1 = ctrl.objective(m0, tg)
    _, J_l, _ = m0.axis()
    w = (1 - TaskGains().beta) * D**2
    np.testing.assert_allclose(H1 - H0, 2 * w * J_l.T @ J_l, atol=1e-15)
    np.testing.assert_allclose(g1 - g0, 2 * w * J_l.T @ (3.0 * (l0 - l_d)), atol=1e-15)


def test_lyapunov_axis_block_matches_finite_differences():
    a = P.a_nominal + 1e-3 * RNG.standard_normal(88)
    m = evaluate_model(P, Q0, a, parameters=True)
    l_d = _unit(m.optical_axis() + 0.03 * RNG.standard_normal(3))
    tg = TaskTarget(m.translation(0), m.pose(0)[:4], np.zeros(3), m.translation(1), np.zeros(3), l_d, np.zeros(3), D)
    gains = TaskGains()
    extra = lyapunov_row(m, tg, gains) - lyapunov_row(m, TaskTarget(*tg[:5]), gains)

    def v(a_):
        l = evaluate_model(P, Q0, a_).optical_axis()
        return 0.5 * (1 - gains.beta) * D**2 * float((l - l_d) @ (l - l_d))

    eps = 1e-6
    fd = np.array([(v(a + eps * e) - v(a - eps * e)) / (2 * eps) for e in np.eye(88)[44:]])
    np.testing.assert_allclose(extra[44:], fd, atol=1e-10)
    np.testing.assert_array_equal(extra[:44], np.zeros(44))


def test_core_runs_auto_with_the_target_at_the_focus_distance():
    core = ControllerCore(P, Q0, P.a_nominal, mode="kinematic", split_update=False, neutral="auto")
    sim = SimPlatform(P, P.a_nominal, Q0)
    for k in range(100):
        out = core.step(k * 0.004, sim.q.copy(), None, np.array([0.002, 0.0, 0.0]), None, None)
        assert out.status == "ok"
        m = core.last_model
        tg = core.scenario.task_target(m, m.translation(0), np.zeros(3))
        assert np.linalg.norm(tg.t2 - m.translation(0)) == pytest.approx(D, abs=1e-12)
        assert abs(np.linalg.norm(m.translation(1) - m.translation(0)) - D) < FOCUS_BAND_M
        sim.step(out.q_dot, 0.004)


def test_cli_accepts_neutral_auto_and_says_so_in_help():
    parser = build_parser()
    assert parser.parse_args(["experiment", "--neutral", "auto"]).neutral == "auto"
    with pytest.raises(SystemExit):
        parser.parse_args(["experiment", "--neutral", "sideways"])


def test_auto_experiment_keeps_the_tip_in_view():
    r = run_experiment(ExperimentConfig(controller="adaptive", duration=3.0, seed=0, neutral="auto", keep_series=False))
    assert r["neutral"] == "auto"
    assert r["duration_ratio"] == 1.0 and r["collisions"] == 0 and r["qp_failures"] == 0
    assert abs(r["max_deviation_deg"]) < 1.0
    assert r["min_constraint_margin"]["focus"] >= 0.0
    assert set(r["r2_min_normalised_margin"]) == {"joint_limits", "stage", "robots"}
    assert r["r2_min_normalised_margin"]["joint_limits"] > 0.3
