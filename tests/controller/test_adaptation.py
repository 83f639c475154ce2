"""Adaptation: the paper's Jacobians against finite differences, QP invariants, gating."""

import numpy as np
import pytest

from controller.control.adaptation_gains import AdaptationGains
from controller.control.adaptive import AdaptiveController
from controller.control.measurement import Measurement
from controller.control.measurement_model import complementary_jacobian, estimated_line, measurement_jacobian
from controller.control.scenario import Scenario, initial_configuration
from controller.control.trajectory import circle
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics import dq
from controller.kinematics.camera import project
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch
from tests.conftest import central_difference

P = make_platform()


def _state(seed):
    a_true = mismatch(seed, "typical", P)
    q = initial_configuration(P, a_true, [0.04, 0.0, 0.12])
    return q, a_true


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_measurement_jacobian_matches_finite_differences(seed):
    q, _ = _state(seed)
    a = P.a_nominal
    J = measurement_jacobian(evaluate_model(P, q, a, parameters=True))
    J_num = central_difference(lambda aa: estimated_line(evaluate_model(P, q, aa))[0], a)
    assert J.shape == (4, 88)
    assert np.abs(J - J_num).max() < 1e-6


@pytest.mark.parametrize("seed", [0, 3])
def test_complementary_jacobian_matches_finite_differences(seed):
    q, _ = _state(seed)
    a = P.a_nominal
    m = evaluate_model(P, q, a, parameters=True)
    N = complementary_jacobian(m)
    tip = central_difference(lambda aa: evaluate_model(P, q, aa).translation(0), a)
    assert np.abs(N[:3] - tip).max() < 1e-6
    # second row: <l21, ω2> with ω2 = 2 ṙ2 r2* (angular velocity of the camera about the line)
    l21 = estimated_line(m)[1]
    r_dot = central_difference(lambda aa: evaluate_model(P, q, aa).pose(1)[:4], a)
    r2c = dq.qconj(m.pose(1)[:4])
    omega = 2 * dq.haminus4(r2c) @ r_dot
    assert np.abs(N[3] - l21 @ omega).max() < 1e-6


def _controller(seed, **gains):
    q, a_true = _state(seed)
    traj = circle(duration=10)
    m = evaluate_model(P, q, P.a_nominal)
    sc = Scenario(traj, m.pose(0)[:4].copy(), m.translation(1).copy())
    return AdaptiveController(P, P.a_nominal, sc, gains=AdaptationGains(**gains)), q, a_true


def _true_pixel(q, a_true):
    mt = evaluate_model(P, q, a_true)
    return project(mt.pose(1), mt.translation(0))


def test_update_reduces_measurement_error_and_keeps_invariants():
    ctrl, q, a_true = _controller(2)
    u, v = _true_pixel(q, a_true)
    errors = []
    for k in range(20):
        assert ctrl.adapt(k / 32, q, Measurement(u, v, 1.0, k / 32, q))
        errors.append(ctrl.last_error_rad)
    assert errors[-1] < 0.1 * errors[0]
    assert ctrl.equality_max < 1e-9
    assert ctrl.lyapunov_max <= 1e-12
    assert np.all(ctrl.a_hat >= ctrl.a_min) and np.all(ctrl.a_hat <= ctrl.a_max)
    # the estimated tip position does not move (N_a,1)
    t0 = evaluate_model(P, q, P.a_nominal).translation(0)
    assert np.allclose(evaluate_model(P, q, ctrl.a_hat).translation(0), t0, atol=1e-6)


def test_zero_residual_gives_no_parameter_change():
    ctrl, q, _ = _controller(0)
    y_hat = estimated_line(evaluate_model(P, q, P.a_nominal))[0]
    K = ctrl.K
    u, v = -y_hat[1] / y_hat[3] * K.fx, -y_hat[2] / y_hat[3] * K.fy  # the estimated pixel
    ctrl.adapt(0.0, q, Measurement(u, v, 1.0, 0.0, q))
    assert np.abs(ctrl.a_hat - P.a_nominal).max() < 1e-9


def test_prepare_then_complete_at_a_later_q_equals_one_update():
    """prepare (tick k) + complete (a later tick, later q) is the same update as adapt at that q, and a
    prepared update whose estimate changed in between (a reset) is dropped."""
    one, q, a_true = _controller(2)
    two, _, _ = _controller(2)
    u, v = _true_pixel(q, a_true)
    q_later = q + 1e-4  # the robot moved between the frame and the completing tick
    m = Measurement(u, v, 1.0, 0.0, q)
    p = two.prepare(0.004, m)
    assert p is not None and two.complete(0.004, q_later, p)
    assert one.adapt(0.004, q_later, m)
    assert np.allclose(two.a_hat, one.a_hat, atol=1e-12)
    assert two.lyapunov_max <= 1e-12 and two.equality_max < 1e-9
    stale = two.prepare(0.008, Measurement(u, v, 1.0, 0.004, q))
    two.reset_estimate()
    assert not two.complete(0.012, q_later, stale) and np.array_equal(two.a_hat, P.a_nominal)


def test_update_in_three_stages_equals_one_update():
    """The live loop's stages: prepare (tick k), update_rows at tick k+1's q, solve_update (tick k+2) give the
    update adapt gives at that q; an estimate changed between the rows and the solve (a reset) drops it."""
    one, q, a_true = _controller(3)
    three, _, _ = _controller(3)
    u, v = _true_pixel(q, a_true)
    q_rows = q + 1e-4
    m = Measurement(u, v, 1.0, 0.0, q)
    p = three.prepare(0.004, m)
    rows = three.update_rows(0.008, q_rows, p)
    assert rows.C.shape == (rows.u.size, 88) and np.array_equal(rows.C[0], rows.lyap) and rows.u[0] == 0.0
    assert three.solve_update(0.012, p, rows)
    assert one.adapt(0.008, q_rows, m)
    np.testing.assert_array_equal(three.a_hat, one.a_hat)
    assert three.lyapunov_max <= 1e-12 and three.equality_max < 1e-9
    p = three.prepare(0.016, Measurement(u, v, 1.0, 0.012, q))
    rows = three.update_rows(0.020, q_rows, p)
    three.reset_estimate()
    assert three.update_rows(0.020, q_rows, p) is None
    assert not three.solve_update(0.024, p, rows) and np.array_equal(three.a_hat, P.a_nominal)


def test_live_core_spreads_an_update_over_three_ticks():
    """ControllerCore with split_update: the tick after the frame's result arrives prepares, the next evaluates the
    rows, the third solves (â changes there and not before): the same â as the headless core's one-tick update."""
    from controller.control.measurement import TipSample
    from controller.runtime.core import ControllerCore

    _, q, a_true = _controller(4)
    u, v = _true_pixel(q, a_true)
    live = ControllerCore(P, q, mode="adaptive", split_update=True)
    changed = []
    for k in range(5):
        before = live.ctrl.a_hat
        live.step(k * 0.004, q, None, None, TipSample(u, v, 1.0, True) if k == 0 else None, 0.0 if k == 0 else None)
        changed.append(live.ctrl.a_hat is not before)
    assert changed == [False, False, False, True, False] and live.ctrl.updates == 1
    headless = ControllerCore(P, q, mode="adaptive", split_update=False)
    headless.step(0.004, q, None, None, TipSample(u, v, 1.0, True), 0.0)
    np.testing.assert_allclose(live.ctrl.a_hat, headless.ctrl.a_hat, rtol=0, atol=1e-12)


def test_gating_counts_and_never_updates():
    ctrl, q, a_true = _controller(1, max_age_s=0.1)
    u, v = _true_pixel(q, a_true)
    assert not ctrl.adapt(1.0, q, Measurement(u, v, 1.0, 0.5, q))  # 0.5 s old
    assert not ctrl.adapt(1.0, q, Measurement(u, v, 0.1, 1.0, q))  # low confidence
    assert not ctrl.adapt(1.0, q, Measurement(u + 5e4, v, 1.0, 1.0, q))  # outlier (> 5°)
    assert ctrl.rejected == {"stale": 1, "outlier": 1, "low_confidence": 1, "qp_failed": 0}
    assert np.array_equal(ctrl.a_hat, P.a_nominal)


def test_short_adaptive_run_corrects_the_view():
    r = run_experiment(ExperimentConfig(controller="adaptive", duration=8, seed=2, keep_series=False))
    assert r["adaptation_updates"] > 200
    assert r["measurement_error_deg"]["end"] < 0.1 * r["measurement_error_deg"]["start"]
    assert r["equality_max"] < 1e-9 and r["lyapunov_max"] <= 1e-12 and r["a_hat_within_bounds"]
    assert r["qp_failures"] == 0 and r["collisions"] == 0
