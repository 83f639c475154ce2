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


def test_render_cli_writes_views_and_the_true_camera(tmp_path, capsys):
    from controller.kinematics.camera import Intrinsics
    from controller.rig.camera_info import camera_info_from_intrinsics, write_camera_info

    nominal = tmp_path / "nominal.yaml"
    write_camera_info(camera_info_from_intrinsics(
        Intrinsics(width=640, height=480, fx=800.0, fy=806.0, cx=322.0, cy=238.0, fov_width=400, fov_height=300),
        "small"), nominal)
    views, truth = tmp_path / "views", tmp_path / "true.yaml"
    base = ["calibrate", "render", "--camera", str(nominal), "--board", "9x6", "--square", "0.02"]
    rc = main([*base, "--focal-error", "0.03", "--k1", "-0.2", "--supersample", "1", "--out", str(views),
               "--truth", str(truth)])
    out = capsys.readouterr().out
    assert rc == 0 and "rendered 15 views" in out
    assert sorted(p.name for p in views.iterdir()) == [f"view{i:02d}.png" for i in range(15)]
    true = load_camera_info(truth)
    assert true.fx == 824.0 and abs(true.fy - 830.18) < 1e-9 and list(true.D) == [-0.2, 0.0, 0.0, 0.0, 0.0]
    img = cv2.imread(str(views / "view00.png"), cv2.IMREAD_GRAYSCALE)
    rvec, tvec = calibration_poses(BOARD, true.K, SIZE)[0]
    np.testing.assert_array_equal(img, render_board_views(BOARD, true.K, true.D, SIZE, [(rvec, tvec)], 1)[0])
    for argv, word in ((["--out", str(views)], "--out"), (["--k1", "2", "--out", str(tmp_path / "v2")], "--k1"),
                       (["--tilt-deg", "85", "--out", str(tmp_path / "v3")], "--tilt-deg")):
        rc = main([*base, *argv])
        err = capsys.readouterr().err
        assert rc == 2 and word in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "v2").exists() and not (tmp_path / "v3").exists()
