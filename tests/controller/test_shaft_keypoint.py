"""The second (shaft) keypoint: its Jacobians against finite differences, the two-line N_â, the oracle and
pipeline, the adaptation with 8 rows, and the experiment option end to end."""

import subprocess
import sys

import numpy as np
import pytest

from controller.control.adaptive import AdaptiveController
from controller.control.measurement import Measurement
from controller.control.measurement_model import camera_line, estimated_line, measurement_jacobian
from controller.control.scenario import Scenario, initial_configuration
from controller.control.shaft_keypoint import (
    SHAFT_DISTANCE_M,
    lines_separated,
    shaft_jacobian,
    shaft_line,
    shaft_point,
    stacked_jacobian,
    stacked_line,
    two_point_complementary_jacobian,
)
from controller.control.trajectory import circle
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics import camera, dq
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch
from controller.sim.measurement import MeasurementPipeline, PipelineOptions, oracle_tracker
from tests.conftest import central_difference

P = make_platform()


def _config(seed, q_noise=0.02):
    """A random configuration near the experiment's start (joints moved by σ ``q_noise`` [rad, m]; 0: the
    true tip at the image centre) and a random â between nominal and a mismatch."""
    rng = np.random.default_rng(seed)
    a_true = mismatch(seed, "typical", P)
    q = initial_configuration(P, a_true, [0.04, 0.0, 0.12]) + rng.normal(0, q_noise, 16)
    a = P.a_nominal + rng.uniform(-1, 1) * (a_true - P.a_nominal)
    return q, a, a_true


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("d", [SHAFT_DISTANCE_M, 0.02])
def test_shaft_jacobian_matches_finite_differences(seed, d):
    q, a, _ = _config(seed)
    J = shaft_jacobian(evaluate_model(P, q, a, parameters=True), d)
    J_num = central_difference(lambda aa: shaft_line(evaluate_model(P, q, aa), d)[0], a)
    assert J.shape == (4, 88)
    assert np.abs(J).max() > 0.1  # not trivially zero
    assert np.abs(J - J_num).max() < 1e-6


@pytest.mark.parametrize("seed", [4, 5])
def test_stacked_jacobian_matches_finite_differences(seed):
    q, a, _ = _config(seed)
    m = evaluate_model(P, q, a, parameters=True)
    J = stacked_jacobian(m)
    J_num = central_difference(lambda aa: stacked_line(evaluate_model(P, q, aa)), a)
    assert J.shape == (8, 88)
    assert np.array_equal(J[:4], measurement_jacobian(m))
    assert np.abs(J - J_num).max() < 1e-6


@pytest.mark.parametrize("seed", [0, 6, 7])
def test_two_point_complementary_jacobian_matches_finite_differences(seed):
    q, a, _ = _config(seed)
    m = evaluate_model(P, q, a, parameters=True)
    N = two_point_complementary_jacobian(m)
    assert N.shape == (4, 88)
    tip = central_difference(lambda aa: evaluate_model(P, q, aa).translation(0), a)
    assert np.abs(N[:3] - tip).max() < 1e-6
    # fourth row: <â, ω1> with ω1 = 2 ṙ1 r1* (the drill's spin about its own axis), R1 columns only
    r_dot = central_difference(lambda aa: evaluate_model(P, q, aa).pose(0)[:4], a)
    omega = 2 * dq.haminus4(dq.qconj(m.pose(0)[:4])) @ r_dot
    axis = m.rotation_matrix(0)[:, 2]
    assert np.abs(N[3] - axis @ omega[1:]).max() < 1e-6
    assert np.all(N[3, 44:] == 0) and np.abs(N[3]).max() > 0.1


def test_shaft_point_is_d_behind_the_tip_along_the_drill_axis():
    q, a, _ = _config(0)
    m = evaluate_model(P, q, a)
    t_s = shaft_point(m, 0.01)
    assert np.isclose(np.linalg.norm(m.translation(0) - t_s), 0.01, atol=1e-15)
    assert np.allclose((m.translation(0) - t_s) / 0.01, m.rotation_matrix(0)[:, 2], atol=1e-14)
    with pytest.raises(ValueError, match="shaft distance must be > 0"):
        shaft_point(m, 0.0)


def test_camera_roll_about_the_tip_line_is_seen_by_the_shaft_line_only():
    """The derivation's reason to drop N_a,2: rolling the camera about the tip line keeps ŷ, moves ŷ_s;
    spinning the drill about its axis keeps both."""
    q, a, _ = _config(1)
    m = evaluate_model(P, q, a)
    t1, t2, r2 = dq.translation(m.pose(0)), dq.translation(m.pose(1)), m.pose(1)[:4]
    t_s = np.concatenate([[0.0], shaft_point(m)])
    l = (t1 - t2) / np.linalg.norm(t1 - t2)
    phi = 1e-3
    roll = np.concatenate([[np.cos(phi / 2)], np.sin(phi / 2) * l[1:]])
    r2_rolled = dq.qmul(roll, r2)
    assert np.allclose(camera_line(t1 - t2, r2_rolled)[0], camera_line(t1 - t2, r2)[0], atol=1e-15)
    moved = np.linalg.norm(camera_line(t_s - t2, r2_rolled)[0] - camera_line(t_s - t2, r2)[0])
    assert moved > 0.1 * phi * np.sin(np.deg2rad(1.0))  # ∝ φ × the lines' angle (≈ 0.7° here)
    sep = np.arccos(np.clip(estimated_line(m)[0] @ shaft_line(m)[0], -1, 1))
    assert 0.2 < np.rad2deg(sep) < 2.0
    assert lines_separated(estimated_line(m)[0], shaft_line(m)[0])
    assert not lines_separated(estimated_line(m)[0], estimated_line(m)[0])


def test_oracle_reports_the_true_shaft_pixel_and_the_pipeline_noises_both():
    q, _, a_true = _config(2, q_noise=0.0)
    true = evaluate_model(P, q, a_true)
    u, v, c, shaft = oracle_tracker(true, shaft_distance=SHAFT_DISTANCE_M)
    assert c == 1.0 and oracle_tracker(true)[:2] == (u, v)
    # the shaft pixel's line through the true camera is the true model's shaft line
    assert np.allclose(camera.pixel_to_line(*shaft), shaft_line(true)[0], atol=1e-12)
    far = oracle_tracker(true, shaft_distance=0.05)  # 5 cm behind the tip: outside the 1920 px image
    assert far is not None and far[3] is None
    opts = PipelineOptions(pixel_noise=2.0)
    one = MeasurementPipeline(opts, oracle_tracker, seed=3).poll(0.0, q, lambda: true)
    two = MeasurementPipeline(opts, lambda m: oracle_tracker(m, shaft_distance=SHAFT_DISTANCE_M), seed=3).poll(
        0.0, q, lambda: true)
    assert one.shaft is None and (two.u, two.v) == (one.u, one.v)  # the tip's noise draws are unchanged
    assert 0 < np.hypot(two.shaft[0] - shaft[0], two.shaft[1] - shaft[1]) < 20


def _controller(seed):
    q, _, a_true = _config(seed, q_noise=0.0)
    m = evaluate_model(P, q, P.a_nominal)
    sc = Scenario(circle(duration=10), m.pose(0)[:4].copy(), m.translation(1).copy())
    return AdaptiveController(P, P.a_nominal, sc), q, a_true


def test_two_point_update_has_8_rows_reduces_both_errors_and_keeps_invariants():
    ctrl, q, a_true = _controller(2)
    u, v, _, shaft = oracle_tracker(evaluate_model(P, q, a_true), shaft_distance=SHAFT_DISTANCE_M)
    p = ctrl.prepare(0.0, Measurement(u, v, 1.0, 0.0, q, shaft))
    assert p is not None and p.rows == 8 and p.N_a.shape == (4, 88)
    tip, sh = [], []
    for k in range(20):
        assert ctrl.adapt(k / 32, q, Measurement(u, v, 1.0, k / 32, q, shaft))
        tip.append(ctrl.last_error_rad)
        sh.append(ctrl.last_shaft_error_rad)
    assert tip[-1] < 0.1 * tip[0] and sh[-1] < 0.1 * sh[0]
    assert ctrl.equality_max < 1e-9 and ctrl.lyapunov_max <= 1e-12
    t0 = evaluate_model(P, q, P.a_nominal).translation(0)  # the tip held (N_a,1)
    assert np.allclose(evaluate_model(P, q, ctrl.a_hat).translation(0), t0, atol=1e-6)
    rep = ctrl.report(a_true)["shaft_keypoint"]
    assert rep["measurement_rows"] == 8 and rep["used"] == 20 and rep["with_shaft"] == 21 and rep["end_on"] == 0
    # a tip-only measurement on the same controller is the paper's 4-row update
    assert ctrl.prepare(1.0, Measurement(u, v, 1.0, 1.0, q)).rows == 4


def test_short_experiment_with_the_second_keypoint_reports_it():
    r = run_experiment(ExperimentConfig(controller="adaptive", duration=3, seed=1, keep_series=False,
                                        second_keypoint=True))
    k = r["shaft_keypoint"]
    assert r["second_keypoint"] is True and r["shaft_distance_mm"] == 5.0
    assert k["measurement_rows"] == 8 and k["with_shaft"] == 96 and k["used"] == 96
    assert k["shaft_error_deg"]["end"] < 0.1 * k["shaft_error_deg"]["start"]
    assert r["lyapunov_max"] <= 1e-12 and r["equality_max"] < 1e-9
    plain = run_experiment(ExperimentConfig(controller="adaptive", duration=0.5, seed=1, keep_series=False))
    assert "shaft_keypoint" not in plain and "second_keypoint" not in plain


def test_second_keypoint_needs_the_oracle_one_line():
    with pytest.raises(ValueError, match="second keypoint needs tracker 'oracle'"):
        ExperimentConfig(controller="adaptive", tracker="unet", second_keypoint=True)
    with pytest.raises(ValueError, match=r"shaft distance must be in \(0, 0.05\] m"):
        ExperimentConfig(second_keypoint=True, shaft_distance=0.2)
    out = subprocess.run([sys.executable, "-m", "controller.cli", "experiment", "--controller", "adaptive",
                          "--tracker", "unet", "--second-keypoint", "--duration", "1"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip() == "fovcam experiment: --second-keypoint needs --tracker oracle (the U-Net gives the tip only)"


def test_live_core_passes_the_shaft_pixel_through_a_split_update():
    """ControllerCore (the live loop's, update spread over three ticks) hands a TipSample's shaft pixel to the
    adaptation; a sample without one (the U-Net's) gives the paper's update."""
    from controller.control.measurement import TipSample
    from controller.runtime.core import ControllerCore

    q, _, a_true = _config(3, q_noise=0.0)
    u, v, _, shaft = oracle_tracker(evaluate_model(P, q, a_true), shaft_distance=SHAFT_DISTANCE_M)
    core = ControllerCore(P, q, mode="adaptive", split_update=True)
    for k, sample in enumerate([TipSample(u, v, 1.0, True, shaft), None, None, TipSample(u, v, 1.0, True), None, None, None]):
        frame_t = None if sample is None else k * 0.004
        core.step(k * 0.004, q, None, None, sample, frame_t)
    sf = core.ctrl.shaft_frames
    assert core.ctrl.updates == 2 and sf["with_shaft"] == 1 and sf["used"] == 1


def test_second_keypoint_with_intrinsics_adaptation():
    ctrl, q, a_true = _controller(4)
    ctrl.adapt_intrinsics()
    u, v, _, shaft = oracle_tracker(evaluate_model(P, q, a_true), shaft_distance=SHAFT_DISTANCE_M)
    p = ctrl.prepare(0.0, Measurement(u, v, 1.0, 0.0, q, shaft))
    assert p.rows == 8 and p.N_a.shape == (4, 91) and p.H.shape == (91, 91)
    sh = []
    for k in range(15):
        assert ctrl.adapt(k / 32, q, Measurement(u, v, 1.0, k / 32, q, shaft))
        sh.append(ctrl.last_shaft_error_rad)
    assert sh[-1] < 0.2 * sh[0] and ctrl.equality_max < 1e-9


def test_compiled_tip_terms_equal_the_generic_line_formula():
    """The tip's compiled measurement Jacobian (``_measurement_kernels``) is :func:`camera_line_jacobian` of the tip."""
    from controller.control.measurement_model import adaptation_parts, camera_line_jacobian
    from controller.control.trajectory import CIRCLE_CENTER

    P = make_platform()
    for seed in range(3):
        rng = np.random.default_rng(seed)
        a = mismatch(seed, "typical", P)
        q = initial_configuration(P, a, CIRCLE_CENTER) + rng.normal(0, 0.02, 16)
        m = evaluate_model(P, q, a, parameters=True)
        r2, h, _, _, J_h, J_r2 = adaptation_parts(m)
        np.testing.assert_allclose(measurement_jacobian(m), camera_line_jacobian(h, J_h, r2, J_r2), atol=1e-12)
        np.testing.assert_allclose(estimated_line(m)[0], camera_line(h, r2)[0], atol=1e-14)
