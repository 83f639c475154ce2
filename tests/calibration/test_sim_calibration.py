"""Calibration in simulation: boards rendered through a known lens, then fovcam calibrate intrinsics recovers it."""

import cv2
import numpy as np

from controller.calibration.board import Chessboard
from controller.calibration.sim_board import BACKGROUND, BLACK, WHITE, calibration_poses, render_board_views
from controller.cli import main
from controller.rig.camera_info import load_camera_info

K_TRUE = np.array([[800.0, 0.0, 322.0], [0.0, 806.0, 238.0], [0.0, 0.0, 1.0]])
D_TRUE = np.array([-0.2, 0.05, 0.001, -0.0005, 0.0])
SIZE = (640, 480)
BOARD = Chessboard(9, 6, 0.02)


def test_rendered_board_corners_sit_where_the_lens_puts_them():
    rvec, tvec = calibration_poses(BOARD, K_TRUE, SIZE)[0]
    img = render_board_views(BOARD, K_TRUE, D_TRUE, SIZE, [(rvec, tvec)])[0]
    assert set(np.unique(img)) >= {int(BLACK), int(WHITE), int(BACKGROUND)}
    truth, _ = cv2.projectPoints(BOARD.object_points().astype(np.float64), rvec, tvec, K_TRUE, D_TRUE)
    ok, found = cv2.findChessboardCorners(img, BOARD.pattern_size)
    assert ok
    found = cv2.cornerSubPix(img, found, (11, 11), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3))
    err = np.linalg.norm(found.reshape(-1, 2) - truth.reshape(-1, 2), axis=1)
    assert err.mean() < 0.2 and err.max() < 0.5  # [px]


def test_calibration_recovers_the_known_lens(tmp_path, capsys):
    poses = calibration_poses(BOARD, K_TRUE, SIZE)
    folder = tmp_path / "views"
    folder.mkdir()
    for i, img in enumerate(render_board_views(BOARD, K_TRUE, D_TRUE, SIZE, poses)):
        cv2.imwrite(str(folder / f"view{i:02d}.png"), img)
    out = tmp_path / "sim.yaml"
    rc = main(["calibrate", "intrinsics", "--images", str(folder), "--board", "9x6", "--square", "0.02",
               "--radial", "2", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "frames: 15 read, 15 used, 0 rejected" in text
    info = load_camera_info(out)
    assert abs(info.fx / K_TRUE[0, 0] - 1) < 0.005 and abs(info.fy / K_TRUE[1, 1] - 1) < 0.005
    assert abs(info.cx - K_TRUE[0, 2]) < 2 and abs(info.cy - K_TRUE[1, 2]) < 2  # [px]
    assert abs(info.D[0] - D_TRUE[0]) < 0.01
    assert abs(info.D[1] - D_TRUE[1]) < 0.02 and info.D[4] == 0.0
