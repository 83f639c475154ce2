"""Distortion in the loop: the camera model reads the lens from camera_info, the measured pixel is undistorted
before the measured line, the renderer and the oracle put the lens into the image, overlays land in the
distorted image, and fovcam experiment takes a true camera and the controller's file."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.experiment.run import ExperimentConfig, experiment_cameras, run_experiment
from controller.kinematics import camera, dq
from controller.kinematics.camera import DEFAULT_INTRINSICS, Intrinsics, perturbed
from controller.kinematics.distortion import distort_pixels
from controller.rig import intrinsics_from_rig, load_rig
from controller.rig.camera_info import (
    CameraInfoError,
    camera_info_from_intrinsics,
    dump_camera_info,
    intrinsics_from_camera_info,
    load_camera_info,
    make_camera_info,
    write_camera_info,
)
from controller.sim.measurement import oracle_tracker
from controller.tracker.lens import apply_lens

ROOT = Path(__file__).resolve().parents[2]
# a wide lens, so that k1 = -0.2 moves the image corner by tens of pixels
WIDE = Intrinsics(width=640, height=480, fx=500.0, fy=505.0, cx=318.0, cy=243.0, fov_width=400, fov_height=300,
                  distortion=(-0.2, 0.03, 0.001, -0.002, 0.0))


def test_measured_pixel_is_undistorted_before_the_measured_line():
    rng = np.random.default_rng(5)
    for p_c in rng.uniform([-0.1, -0.08, -0.6], [0.1, 0.08, -0.4], (50, 3)):
        seen = camera.distort_uv(camera.project_camera(p_c, WIDE), WIDE)  # where the tip appears
        y = camera.pixel_to_line(*seen, WIDE)
        np.testing.assert_allclose(y, np.concatenate([[0.0], p_c / np.linalg.norm(p_c)]), atol=1e-9)
        pin = camera.project_camera(p_c, WIDE)
        assert np.allclose(camera.undistort_uv(*seen, WIDE), pin, atol=1e-7)
    corner = camera.from_image(0.0, 0.0, WIDE)
    assert np.hypot(*np.subtract(camera.undistort_uv(*corner, WIDE), corner)) > 30  # [px]: the lens matters here
    # the nominal pinhole: nothing to remove, the line is the paper's
    assert camera.undistort_uv(12.5, -3.0) == (12.5, -3.0)
    np.testing.assert_array_equal(camera.pixel_to_line(12.5, -3.0), camera.pixel_to_line(12.5, -3.0, DEFAULT_INTRINSICS))
    with pytest.raises(ValueError, match="distortion must be 5 finite"):
        Intrinsics(distortion=(0.1, 0.0))


def test_overlay_points_are_drawn_in_the_distorted_image():
    x_cam = dq.from_rt([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.5])  # at z = 0.5 m, looking down (−k)
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-0.2, 0.2, (20, 2)), np.zeros(20)])
    uv = camera.project_points(x_cam, pts, WIDE)
    for p, got in zip(pts, uv, strict=True):
        expected = camera.distort_uv(camera.project(x_cam, p, WIDE), WIDE)
        np.testing.assert_allclose(got, expected, atol=1e-9)
    pinhole = camera.project_points(x_cam, pts, DEFAULT_INTRINSICS)
    for p, got in zip(pts, pinhole, strict=True):
        np.testing.assert_allclose(got, camera.project(x_cam, p), atol=1e-9)


def test_camera_info_lens_reaches_the_camera_model(tmp_path):
    info = camera_info_from_intrinsics(WIDE, "wide")
    K = intrinsics_from_camera_info(write_camera_info(info, tmp_path / "wide.yaml"), 400, 300)
    assert K == WIDE
    skewed = make_camera_info("s", 640, 480, [[500, 1.0, 318], [0, 505, 243], [0, 0, 1]], [0] * 5)
    with pytest.raises(CameraInfoError, match="skew"):
        intrinsics_from_camera_info(skewed, 400, 300)
    with pytest.raises(CameraInfoError, match="real FoV 700x300 px exceeds"):
        intrinsics_from_camera_info(info, 700, 300)
    # a rig whose camera_info has a lens: the rig's intrinsics carry it
    rigs = tmp_path / "rigs"
    shutil.copytree(ROOT / "rigs", rigs)
    toml = rigs / "paper.toml"
    toml.write_text(toml.read_text().replace('"../controller/tracker/weights/lite.pt"',
                                             repr(str(ROOT / "controller" / "tracker" / "weights" / "lite.pt"))))
    lensed = perturbed(intrinsics_from_rig(load_rig(rigs / "paper.toml")), 0.0, -0.2)
    write_camera_info(camera_info_from_intrinsics(lensed, "paper_microscope"), rigs / "cameras" / "paper_camera_info.yaml")
    K = intrinsics_from_rig(load_rig(rigs / "paper.toml"))
    assert K.distortion == (-0.2, 0.0, 0.0, 0.0, 0.0) and K.fx == DEFAULT_INTRINSICS.fx


def test_renderer_and_oracle_put_the_lens_in_the_image():
    frame = np.zeros((480, 640, 3), np.uint8)
    frame[40, 40] = 255  # a dot near the corner of the pinhole frame
    out, uv = apply_lens(frame, camera.from_image(40.0, 40.0, WIDE), WIDE)
    assert out.shape == frame.shape and out.dtype == np.uint8
    row, col = np.unravel_index(np.argmax(out[..., 0]), out.shape[:2])
    col_d, row_d = distort_pixels([[40.0, 40.0]], WIDE.matrix, WIDE.distortion)[0]
    assert np.hypot(col - col_d, row - row_d) <= 1.0 and np.hypot(col - 40, row - 40) > 15
    assert np.allclose(camera.to_image(*uv, WIDE), (col_d, row_d))
    same, uv0 = apply_lens(frame, (1.0, 2.0), DEFAULT_INTRINSICS)
    assert same is frame and uv0 == (1.0, 2.0)

    class TrueModel:  # the tip 0.1 m off-axis, 0.5 m in front of a camera at the origin
        def rotation_matrix(self, i):
            return np.eye(3)

        def translation(self, i):
            return np.array([0.1, -0.05, -0.5]) if i == 0 else np.zeros(3)

    u, v, conf = oracle_tracker(TrueModel(), WIDE)
    assert conf == 1.0
    np.testing.assert_allclose((u, v), camera.distort_uv(camera.project_camera([0.1, -0.05, -0.5], WIDE), WIDE))


def test_experiment_cameras_and_the_measured_line(tmp_path):
    true, ctrl = experiment_cameras(ExperimentConfig(controller="adaptive", true_focal_error=0.03, true_k1=-0.2))
    assert true.fx == pytest.approx(1.03 * DEFAULT_INTRINSICS.fx, rel=1e-15) and true.distortion[0] == -0.2
    assert ctrl == DEFAULT_INTRINSICS
    truth_file = tmp_path / "true.yaml"
    write_camera_info(camera_info_from_intrinsics(true, "true"), truth_file)
    _, ctrl = experiment_cameras(ExperimentConfig(controller="adaptive", controller_intrinsics=str(truth_file)))
    assert ctrl == true
    with pytest.raises(ValueError, match="tracker 'oracle'"):
        ExperimentConfig(tracker="unet", true_k1=-0.2)

    # exact kinematics (mismatch none): with the true camera's file the measured line is the estimated one,
    # with the nominal pinhole the 3 % focal error shows as a measurement error
    def max_error_deg(**kw):
        r = run_experiment(ExperimentConfig(controller="adaptive", mismatch="none", duration=2.0, true_focal_error=0.03,
                                            true_k1=-0.2, neutral="fixed", **kw))
        return max(r["series"]["measurement_error_deg"])

    assert max_error_deg(controller_intrinsics=str(truth_file)) < 1e-7
    assert max_error_deg() > 1e-4


def test_experiment_cli_rejects_bad_camera_options(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    text = dump_camera_info(load_camera_info(ROOT / "rigs" / "cameras" / "paper_camera_info.yaml"))
    bad.write_text(text.replace("camera_matrix:\n  rows: 3\n  cols: 3", "camera_matrix:\n  rows: 3\n  cols: 4"))
    out_json = tmp_path / "r.json"
    for argv, words in (
        (["--controller-intrinsics", str(bad)], ["--controller-intrinsics", "camera_matrix", "is 3×4, expected 3×3"]),
        (["--controller-intrinsics", str(tmp_path / "none.yaml")], ["--controller-intrinsics", "no such file"]),
        (["--tracker", "unet", "--true-k1", "-0.2"], ["--true-k1", "--tracker oracle"]),
    ):
        rc = main(["experiment", "--controller", "adaptive", "--duration", "1", "--json", str(out_json), *argv])
        err = capsys.readouterr().err
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert all(w in err for w in words), err
    for argv, word in ((["--true-focal-error", "0.7"], "--true-focal-error must be in (-0.5, 0.5)"),
                       (["--true-k1", "-3"], "--true-k1 must be in [-1, 1]")):
        with pytest.raises(SystemExit) as e:
            main(["experiment", *argv])
        assert e.value.code == 2 and word in capsys.readouterr().err
    assert not out_json.exists()
