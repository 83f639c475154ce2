"""Intrinsics adaptation: the new Jacobians against finite differences, the extended QP's invariants,
recovery of the focal length and principal point where they are observable, the experiment option."""

from dataclasses import replace

import numpy as np
import pytest

from controller.cli import main
from controller.control.adaptive import AdaptiveController
from controller.control.intrinsics_adaptation import (
    IntrinsicsBounds,
    estimated_intrinsics,
    measured_line,
    measured_line_jacobian,
)
from controller.control.measurement import Measurement
from controller.control.measurement_model import estimated_line
from controller.control.scenario import Scenario, initial_configuration
from controller.control.trajectory import circle
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics import camera
from controller.kinematics.distortion import distort_normalised_jacobian, distort_pixels
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch
from tests.conftest import central_difference

P = make_platform()
MICROSCOPE = camera.DEFAULT_INTRINSICS
WIDE = camera.Intrinsics(fx=1500.0, fy=1510.0, cx=950.0, cy=545.0, distortion=(-0.2, 0.05, 0.001, -0.0005, 0.01))
CAMERAS = {"microscope": MICROSCOPE, "microscope k1 -0.2": camera.perturbed(MICROSCOPE, 0.0, -0.2), "wide": WIDE}


@pytest.mark.parametrize("xy", [(0.0, 0.0), (0.3, -0.2), (-0.5, 0.35)])
def test_lens_jacobian_matches_finite_differences(xy):
    D = np.array(WIDE.distortion)
    J_num = central_difference(lambda p: distort_pixels(p, np.eye(3), D)[0], np.array(xy))  # K = I: normalised
    np.testing.assert_allclose(distort_normalised_jacobian(*xy, D), J_num, atol=1e-8)
    np.testing.assert_array_equal(distort_normalised_jacobian(*xy, np.zeros(5)), np.eye(2))


@pytest.mark.parametrize("name", sorted(CAMERAS))
@pytest.mark.parametrize("uv", [(0.0, 0.0), (310.0, -220.0), (-900.0, 500.0)])
def test_measured_line_jacobian_matches_finite_differences(name, uv):
    K = CAMERAS[name]
    c = np.array([1.02, K.cx + 7.0, K.cy - 4.0])  # away from the nominal values
    J = measured_line_jacobian(*uv, K, c)
    J_num = central_difference(lambda cc: measured_line(*uv, K, cc), c)
    assert J.shape == (4, 3) and not J[0].any()
    np.testing.assert_allclose(J, J_num, rtol=1e-5, atol=1e-6 * np.abs(J).max())
    # at the nominal values it is the controller's measured line; the image pixel is K-centred whatever c is
    nominal = np.array([1.0, K.cx, K.cy])
    np.testing.assert_allclose(measured_line(*uv, K, nominal), camera.pixel_to_line(*uv, K), atol=1e-15)
    Kc = estimated_intrinsics(K, c)
    assert (Kc.fx, Kc.fy, Kc.cx, Kc.cy, Kc.distortion) == (1.02 * K.fx, 1.02 * K.fy, K.cx + 7, K.cy - 4, K.distortion)


def _controller(a_hat=None, prior=None, K=MICROSCOPE, bounds=None):
    a_true = mismatch(2, "typical", P)
    q = initial_configuration(P, a_true, [0.04, 0.0, 0.12])
    m = evaluate_model(P, q, P.a_nominal)
    sc = Scenario(circle(duration=10), m.pose(0)[:4].copy(), m.translation(1).copy())
    ctrl = AdaptiveController(P, P.a_nominal if a_hat is None else a_hat, sc, intrinsics=K, prior=prior)
    assert ctrl.qp.n == 88 and ctrl.intrinsics_estimate is None  # off by default
    ctrl.adapt_intrinsics(bounds)
    assert ctrl.qp.n == 91
    return ctrl, q, a_true


def _pixel(q, a, K):
    """The centre-adjusted pixel (K's principal point) of the tip of model ``a`` through camera ``K``."""
    mt = evaluate_model(P, q, a)
    return camera.distort_uv(camera.project(mt.pose(1), mt.translation(0), K), K)


def test_update_with_intrinsics_reduces_the_error_and_keeps_the_invariants():
    ctrl, q, a_true = _controller()
    true_K = camera.perturbed(MICROSCOPE, 0.03)
    u, v = _pixel(q, a_true, true_K)
    errors = []
    for k in range(20):
        assert ctrl.adapt(k / 32, q, Measurement(u, v, 1.0, k / 32, q))
        errors.append(ctrl.last_error_rad)
    assert errors[-1] < 0.1 * errors[0]
    assert ctrl.equality_max < 1e-9 and ctrl.lyapunov_max <= 1e-12
    est = ctrl.intrinsics_estimate
    assert np.all(est.c_hat >= est.c_min) and np.all(est.c_hat <= est.c_max) and not np.array_equal(est.c_hat,
                                                                                                   est.c_nominal)
    t0 = evaluate_model(P, q, P.a_nominal).translation(0)  # N_a,1: the estimated tip does not move
    assert np.allclose(evaluate_model(P, q, ctrl.a_hat).translation(0), t0, atol=1e-6)
    report = ctrl.report(a_true, true_K)["intrinsics"]
    assert report["true"]["focal_scale"] == pytest.approx(1.03) and report["start"]["fx"] == MICROSCOPE.fx
    ctrl.reset_estimate()
    assert np.array_equal(est.c_hat, est.c_nominal) and np.array_equal(ctrl.a_hat, P.a_nominal)


def test_zero_residual_moves_nothing():
    ctrl, q, _ = _controller()
    y_hat = estimated_line(evaluate_model(P, q, P.a_nominal))[0]
    u, v = -y_hat[1] / y_hat[3] * MICROSCOPE.fx, -y_hat[2] / y_hat[3] * MICROSCOPE.fy
    ctrl.adapt(0.0, q, Measurement(u, v, 1.0, 0.0, q))
    assert np.abs(ctrl.a_hat - P.a_nominal).max() < 1e-9
    assert np.abs(ctrl.intrinsics_estimate.c_hat - ctrl.intrinsics_estimate.c_nominal).max() < 1e-9


@pytest.mark.parametrize("name", ["microscope", "wide"])
def test_known_kinematics_recover_focal_length_and_principal_point(name):
    """Exact kinematics held (bounds = nominal): the tip seen at nine places in the image is all the
    intrinsics need; ĉ converges to the true camera (fx +3 %, principal point (+12, −8) px)."""
    K = CAMERAS[name]
    a = P.a_nominal
    held = (a.copy(), a.copy(), np.full(88, 1e-9))
    ctrl, _, _ = _controller(a_hat=a, prior=held, K=K)
    q0 = initial_configuration(P, a, [0.04, 0.0, 0.12])  # the tip at the image centre
    true_K = replace(K, fx=1.03 * K.fx, fy=1.03 * K.fy, cx=K.cx + 12.0, cy=K.cy - 8.0)
    scale = 0.6 if name == "microscope" else 10.0  # [deg] spreads the tip to ±530 px, ±310 px
    poses = []
    for d14 in (-1, 0, 1):
        for d10 in (-0.5, 0, 0.5):
            q = q0.copy()
            q[14] += np.deg2rad(scale * d14)
            q[10] += np.deg2rad(scale * d10)
            col, row = camera.to_image(*_pixel(q, a, true_K), true_K)
            assert 0 <= col < K.width and 0 <= row < K.height
            poses.append((q, *camera.from_image(col, row, K)))  # the tracker centres on K's principal point
    k = 0
    for _ in range(40):
        for q, u, v in poses:
            assert ctrl.adapt(k / 32, q, Measurement(u, v, 1.0, k / 32, q))
            k += 1
    assert ctrl.last_error_rad < 1e-7 and np.array_equal(ctrl.a_hat, a)  # [rad]; the QP tolerance's floor
    Kc = ctrl.intrinsics_estimate.intrinsics
    assert abs(Kc.fx / true_K.fx - 1) < 1e-4 and abs(Kc.fy / true_K.fy - 1) < 1e-4
    assert abs(Kc.cx - true_K.cx) < 0.05 and abs(Kc.cy - true_K.cy) < 0.05  # [px]


def test_bounds_hold_the_estimate():
    ctrl, q, a_true = _controller(bounds=IntrinsicsBounds(focal_fraction=0.01, principal_point_px=1.0))
    u, v = _pixel(q, a_true, camera.perturbed(MICROSCOPE, 0.3))
    for k in range(30):
        ctrl.adapt(k / 32, q, Measurement(u, v, 1.0, k / 32, q))
    est = ctrl.intrinsics_estimate
    assert np.all(est.c_hat >= est.c_min - 1e-12) and np.all(est.c_hat <= est.c_max + 1e-12)
    np.testing.assert_allclose(est.c_min, [0.99, 959.0, 539.0]) and np.testing.assert_allclose(est.c_max,
                                                                                              [1.01, 961.0, 541.0])
    with pytest.raises(ValueError, match="focal_fraction"):
        IntrinsicsBounds(focal_fraction=0.0)
    with pytest.raises(ValueError, match="principal_point_px"):
        IntrinsicsBounds(principal_point_px=-1.0)


def test_experiment_adapt_intrinsics():
    r = run_experiment(ExperimentConfig(controller="adaptive", duration=4, seed=2, keep_series=False,
                                        true_focal_error=0.03, true_k1=-0.2, adapt_intrinsics=True))
    assert r["adapt_intrinsics"] is True and r["adaptation_updates"] > 100
    assert r["equality_max"] < 1e-9 and r["lyapunov_max"] <= 1e-12 and r["qp_failures"] == 0
    c = r["intrinsics"]
    assert c["start"]["fx"] == MICROSCOPE.fx and c["true"]["fx"] == pytest.approx(1.03 * MICROSCOPE.fx)
    assert 0.9 <= c["end"]["focal_scale"] <= 1.1 and abs(c["end"]["cx"] - 960) <= 50 and abs(c["end"]["cy"] - 540) <= 50
    off = run_experiment(ExperimentConfig(controller="adaptive", duration=0.5, seed=2, keep_series=False))
    assert off["adapt_intrinsics"] is False and "intrinsics" not in off


def test_experiment_cli_adapt_intrinsics_needs_the_adaptive_controller(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(["experiment", "--controller", "kinematic", "--adapt-intrinsics", "--duration", "1", "--json", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "--adapt-intrinsics needs --controller adaptive" in err
    assert not out.exists()
    rc = main(["experiment", "--controller", "adaptive", "--adapt-intrinsics", "--duration", "1", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "intrinsics seed   0: fx 39064.1 -> " in text and "(true 39064.1)" in text


def test_switching_on_drops_an_update_prepared_without_the_intrinsics():
    a_true = mismatch(2, "typical", P)
    q = initial_configuration(P, a_true, [0.04, 0.0, 0.12])
    m = evaluate_model(P, q, P.a_nominal)
    ctrl = AdaptiveController(P, P.a_nominal, Scenario(circle(duration=10), m.pose(0)[:4].copy(), m.translation(1).copy()))
    u, v = _pixel(q, a_true, MICROSCOPE)
    p = ctrl.prepare(0.0, Measurement(u, v, 1.0, 0.0, q))
    assert p is not None and p.H.shape == (88, 88)
    ctrl.adapt_intrinsics()
    assert not ctrl.complete(0.0, q, p) and np.array_equal(ctrl.a_hat, P.a_nominal)
    assert ctrl.adapt(0.004, q, Measurement(u, v, 1.0, 0.004, q))  # the next one, with the 91 variables
