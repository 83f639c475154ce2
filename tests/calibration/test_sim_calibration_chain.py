"""Calibration then hand-eye in simulation, end to end: intrinsics calibrated from rendered boards (fx,
fy within 0.5 %, k1 within 0.01), then hand-eye with *that* file instead of the true camera
(``test_handeye.py``: within 1 mm and 0.2° with the truth). The rotation stays within 0.2°; the
translation is as good as the focal length times the working distance: the file's fx −0.23 % (OpenCV's
σ 0.19 %) at 0.45–0.6 m puts the mount 2.3–2.5 mm off, about 80 % of it along the optical axis."""

import cv2
import numpy as np

from controller.calibration.detect import select_views
from controller.calibration.handeye import board_in_camera, calibrate_hand_eye
from controller.calibration.sim_board import calibration_poses, render_board_views
from controller.cli import main
from controller.rig.camera_info import load_camera_info
from tests.calibration.test_handeye import BOARD, SIZE, D, K, _scene


def test_calibrated_intrinsics_then_hand_eye_recover_the_camera_and_its_mount(tmp_path, capsys):
    folder = tmp_path / "views"
    folder.mkdir()
    for i, img in enumerate(render_board_views(BOARD, K, D, SIZE, calibration_poses(BOARD, K, SIZE))):
        cv2.imwrite(str(folder / f"view{i:02d}.png"), img)
    out = tmp_path / "calibrated.yaml"
    assert main(["calibrate", "intrinsics", "--images", str(folder), "--board", "9x6", "--square", "0.02",
                 "--radial", "2", "--out", str(out)]) == 0
    capsys.readouterr()
    info = load_camera_info(out)
    assert abs(info.fx / K[0, 0] - 1) < 0.005 and abs(info.fy / K[1, 1] - 1) < 0.005
    assert abs(info.D[0] - D[0]) < 0.01
    K_cal, D_cal = np.asarray(info.K), np.asarray(info.D)
    assert not np.allclose(K_cal, K)  # the calibrated camera, not the truth

    X, flange, board_cam = _scene()
    images = render_board_views(BOARD, K, D, SIZE, [(cv2.Rodrigues(R)[0].ravel(), t) for R, t in board_cam])
    views, rejected = select_views([(f"pose{i:02d}", im) for i, im in enumerate(images)], BOARD)
    assert not rejected and len(views) == 12
    for name, (R, t) in calibrate_hand_eye(flange, board_in_camera(views, BOARD, K_cal, D_cal)).items():
        t_err_m = np.linalg.norm(t - X[1])
        r_err_deg = np.rad2deg(np.linalg.norm(cv2.Rodrigues(X[0].T @ R)[0]))
        along_axis_m = abs((t - X[1]) @ X[0][:, 2])  # the camera's optical axis (OpenCV z) in the flange frame
        assert r_err_deg < 0.2 and t_err_m < 3e-3 and along_axis_m > 0.7 * t_err_m, (name, t_err_m, r_err_deg)
