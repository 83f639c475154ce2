"""Hand-eye calibration in simulation: boards rendered from robot poses, the camera mount recovered by
Tsai, Park and Daniilidis within 1 mm and 0.2°."""

import cv2
import numpy as np

from controller.calibration.board import Chessboard
from controller.calibration.detect import select_views
from controller.calibration.handeye import (
    METHODS,
    OPENCV_TO_RIG,
    board_in_camera,
    board_spread,
    calibrate_hand_eye,
    rig_effector,
)
from controller.calibration.sim_board import render_board_views
from controller.kinematics import dq
from controller.kinematics.chain import pose_from_xyz_rpy

K = np.array([[800.0, 0.0, 322.0], [0.0, 806.0, 238.0], [0.0, 0.0, 1.0]])
D = np.array([-0.2, 0.05, 0.001, -0.0005, 0.0])
SIZE = (640, 480)
BOARD = Chessboard(9, 6, 0.02)


def _rot(rpy_deg):
    R = np.eye(3)
    for axis, a in zip(np.eye(3), np.deg2rad(rpy_deg), strict=True):
        R = R @ cv2.Rodrigues(axis * a)[0]
    return R


def _scene(n=12, seed=4):
    """True camera → flange X, board → base, and per view the flange → base and board → camera poses."""
    rng = np.random.default_rng(seed)
    X = (_rot([4.0, -3.0, 92.0]), np.array([0.012, -0.021, 0.083]))
    Rb, tb = _rot([0.0, 0.0, 20.0]), np.array([0.45, 0.05, 0.02])  # board -> base
    centre = np.array([(BOARD.cols - 1) / 2, (BOARD.rows - 1) / 2, 0.0]) * BOARD.square_m
    flange, board_cam = [], []
    for _ in range(n):
        tilt = np.deg2rad(rng.uniform(10, 30))
        az = rng.uniform(0, 2 * np.pi)
        z_c = np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])  # toward the board
        x0 = np.cross([0.0, 1.0, 0.0], z_c)
        x0 /= np.linalg.norm(x0)
        roll = rng.uniform(-0.6, 0.6)
        y0 = np.cross(z_c, x0)
        x_c, y_c = np.cos(roll) * x0 + np.sin(roll) * y0, -np.sin(roll) * x0 + np.cos(roll) * y0
        R_cb = np.column_stack([x_c, y_c, z_c])  # camera -> board
        t_cb = centre + rng.uniform(-0.02, 0.02, 3) * [1, 1, 0] - rng.uniform(0.45, 0.6) * z_c
        R_cw, t_cw = Rb @ R_cb, Rb @ t_cb + tb  # camera -> base
        R_g = R_cw @ X[0].T  # flange -> base = (camera -> base) X^-1
        flange.append((R_g, t_cw - R_g @ X[1]))
        board_cam.append((R_cb.T, -R_cb.T @ t_cb))
    return X, flange, board_cam


def test_hand_eye_recovers_the_camera_mount_from_rendered_views():
    X, flange, board_cam = _scene()
    images = render_board_views(BOARD, K, D, SIZE, [(cv2.Rodrigues(R)[0].ravel(), t) for R, t in board_cam])
    views, rejected = select_views([(f"pose{i:02d}", im) for i, im in enumerate(images)], BOARD)
    assert not rejected and len(views) == 12
    measured = board_in_camera(views, BOARD, K, D)
    for (R, t), (R_true, t_true) in zip(measured, board_cam, strict=True):  # solvePnP on the rendered corners
        assert np.linalg.norm(t - t_true) < 1e-3 and np.linalg.norm(cv2.Rodrigues(R_true.T @ R)[0]) < np.deg2rad(0.1)
    results = calibrate_hand_eye(flange, measured)
    assert set(results) == set(METHODS) == {"Tsai", "Park", "Daniilidis"}
    for name, (R, t) in results.items():
        t_err = np.linalg.norm(t - X[1])
        r_err = np.rad2deg(np.linalg.norm(cv2.Rodrigues(X[0].T @ R)[0]))
        assert t_err < 1e-3 and r_err < 0.2, (name, t_err, r_err)
        spread_m, spread_rad = board_spread(flange, measured, (R, t))
        assert spread_m < 2e-3 and spread_rad < np.deg2rad(0.3)
    # the exact X: board_spread is zero on the true board poses
    assert max(board_spread(flange, board_cam, X)) < 1e-9


def test_rig_effector_is_the_camera_frame_turned_to_minus_k():
    R, t = _rot([4.0, -3.0, 92.0]), np.array([0.012, -0.021, 0.083])
    trans, euler_deg = rig_effector((R, t))
    pose = pose_from_xyz_rpy(np.concatenate([trans, np.deg2rad(euler_deg)]))
    np.testing.assert_allclose(dq.rotation_matrix(dq.rotation(pose)), R @ OPENCV_TO_RIG, atol=1e-12)
    np.testing.assert_allclose(dq.translation(pose)[1:], t, atol=1e-12)
    # OpenCV's optical axis (+z of the camera) is the rig's -k
    np.testing.assert_allclose((R @ OPENCV_TO_RIG)[:, 2], -R[:, 2])


def _quat(R):
    return dq.from_rotation_matrix(R)  # (w, x, y, z)


def test_handeye_cli_prints_three_methods_and_the_rig_effector(tmp_path, capsys):
    import re

    from controller.cli import main
    from controller.kinematics.camera import Intrinsics
    from controller.rig.camera_info import camera_info_from_intrinsics, write_camera_info

    X, flange, board_cam = _scene()
    images = render_board_views(BOARD, K, D, SIZE, [(cv2.Rodrigues(R)[0].ravel(), t) for R, t in board_cam])
    lines = ["image,x_m,y_m,z_m,qw,qx,qy,qz"]
    for i, (img, (R, t)) in enumerate(zip(images, flange, strict=True)):
        cv2.imwrite(str(tmp_path / f"pose{i:02d}.png"), img)
        lines.append(f"pose{i:02d}.png," + ",".join(repr(float(v)) for v in [*t, *_quat(R)]))
    cv2.imwrite(str(tmp_path / "empty.png"), np.full((480, 640), 128, np.uint8))
    lines.append("empty.png,0.4,0,0.5,1,0,0,0")
    (tmp_path / "poses.csv").write_text("\n".join(lines) + "\n")
    cam = tmp_path / "cam.yaml"
    write_camera_info(camera_info_from_intrinsics(Intrinsics(width=640, height=480, fx=800.0, fy=806.0, cx=322.0,
                                                             cy=238.0, fov_width=400, fov_height=300,
                                                             distortion=tuple(D)), "sim"), cam)
    base = ["calibrate", "handeye", "--intrinsics", str(cam), "--board", "9x6", "--square", "0.02"]
    rc = main([*base, "--poses", str(tmp_path / "poses.csv")])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "views: 12 used, 1 without a board: empty.png" in out
    assert all(re.search(rf"^{m}\s", out, re.M) for m in ("Tsai", "Park", "Daniilidis"))
    m = re.search(r"effector = \{ translation_m = \[(.*)\], euler_xyz_deg = \[(.*)\] \}", out)
    trans = np.array([float(v) for v in m[1].split(",")])
    euler = np.deg2rad([float(v) for v in m[2].split(",")])
    pose = pose_from_xyz_rpy(np.concatenate([trans, euler]))
    R = dq.rotation_matrix(dq.rotation(pose)) @ OPENCV_TO_RIG  # back to OpenCV's camera frame
    assert np.linalg.norm(trans - X[1]) < 1e-3
    assert np.rad2deg(np.linalg.norm(cv2.Rodrigues(X[0].T @ R)[0])) < 0.2

    (tmp_path / "bad.csv").write_text("image,x_m,y_m,z_m,qw,qx,qy\npose00.png,0,0,0,1,0,0\n")
    (tmp_path / "badq.csv").write_text(lines[0] + "\npose00.png,0,0,0,1,0.1,0,0\n")
    (tmp_path / "noimg.csv").write_text(lines[0] + "\nnowhere.png,0,0,0,1,0,0,0\n")
    (tmp_path / "two.csv").write_text("\n".join(lines[:3]) + "\n")
    for csv_name, word in (("bad.csv", "missing column(s) qz"), ("badq.csv", "line 2: quaternion norm"),
                           ("noimg.csv", "line 2: no such image"), ("none.csv", "cannot read"),
                           ("two.csv", "needs at least 3")):
        rc = main([*base, "--poses", str(tmp_path / csv_name)])
        err = capsys.readouterr().err
        assert rc == 2 and word in err and len(err.strip().splitlines()) == 1, err
