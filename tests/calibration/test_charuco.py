"""ChArUco boards: OpenCV's generated board rendered through a known lens, found by
cv2.aruco.CharucoDetector, calibrated by fovcam calibrate intrinsics --charuco; bad input."""

import cv2
import numpy as np
import pytest

from controller.calibration.board import Chessboard
from controller.calibration.charuco import CharucoTarget, select_charuco_views
from controller.calibration.sim_board import BACKGROUND, BLACK, WHITE, calibration_poses, render_texture_views
from controller.cli import main
from controller.rig.camera_info import load_camera_info

K_TRUE = np.array([[800.0, 0.0, 322.0], [0.0, 806.0, 238.0], [0.0, 0.0, 1.0]])
D_TRUE = np.array([-0.2, 0.05, 0.001, -0.0005, 0.0])
SIZE = (640, 480)
TARGET = CharucoTarget(8, 6, 0.025, 0.018)  # 8x6 squares, 7x5 inner corners, DICT_5X5_100
PX_PER_SQUARE, MARGIN_PX = 100, 50


def charuco_poses(target: CharucoTarget = TARGET, K=K_TRUE) -> list[tuple[np.ndarray, np.ndarray]]:
    """sim_board's fifteen calibration poses of the board's inner-corner grid, board → camera."""
    s = target.square_m
    grid = Chessboard(target.cols - 1, target.rows - 1, s)  # the inner corners start at (s, s) on a ChArUco board
    return [(r, t - cv2.Rodrigues(r)[0] @ np.array([s, s, 0.0]))
            for r, t in calibration_poses(grid, K, SIZE, width_fraction=0.55)]


def charuco_views(target: CharucoTarget = TARGET, K=K_TRUE, D=D_TRUE, poses=None,
                  supersample: int = 2) -> list[np.ndarray]:
    """Views of OpenCV's generated image of ``target`` at ``poses`` (default :func:`charuco_poses`)
    through camera ``K`` and lens ``D``."""
    s = target.square_m
    tex = target.cv_board().generateImage((target.cols * PX_PER_SQUARE + 2 * MARGIN_PX,
                                           target.rows * PX_PER_SQUARE + 2 * MARGIN_PX), marginSize=MARGIN_PX)
    tex = np.where(tex > 127, WHITE, BLACK).astype(np.uint8)
    poses = charuco_poses(target, K) if poses is None else poses
    # texture pixel centres: board (x, y) [m] -> MARGIN + x * px/m - 0.5 (generateImage's corner at MARGIN + s px/m)
    return render_texture_views(tex, PX_PER_SQUARE / s, (MARGIN_PX - 0.5, MARGIN_PX - 0.5), K, D, SIZE, poses,
                                supersample)


@pytest.fixture(scope="module")
def views_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("charuco")
    for i, img in enumerate(charuco_views()):
        cv2.imwrite(str(d / f"view{i:02d}.png"), img)
    return d


def test_detector_finds_partial_boards_at_the_lens_corners():
    imgs = charuco_views()
    assert {int(BACKGROUND)} < set(np.unique(imgs[0]))
    views, rejected = select_charuco_views([(f"v{i}", im) for i, im in enumerate(imgs)], TARGET)
    assert not rejected and len(views) == 15
    counts = [len(v.ids) for v in views]
    assert max(counts) == TARGET.n_corners == 35 and min(counts) < 35  # boards cut by the image edge still count
    errors = []
    for v, (rvec, tvec) in zip(views, charuco_poses(), strict=True):  # each corner where the lens puts it
        np.testing.assert_array_equal(v.object_points, TARGET.corner_points()[v.ids])
        truth, _ = cv2.projectPoints(v.object_points.astype(np.float64), rvec, tvec, K_TRUE, D_TRUE)
        errors.append(np.linalg.norm(v.corners - truth.reshape(-1, 2), axis=1))
    errors = np.concatenate(errors)
    assert errors.mean() < 0.2 and errors.max() < 1.0  # [px]


def test_charuco_calibration_recovers_the_known_lens(tmp_path, capsys, views_dir):
    out = tmp_path / "charuco.yaml"
    rc = main(["calibrate", "intrinsics", "--images", str(views_dir), "--charuco", "--board", "8x6", "--square",
               "0.025", "--marker", "0.018", "--radial", "2", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and "frames: 15 read, 15 used, 0 rejected; image 640x480 px" in text
    assert "view00.png: RMS" in text and "ChArUco corners" in text and "coverage: corners in" in text
    rms = float(text.split("RMS reprojection error: ")[1].split(" px")[0])
    assert rms < 0.3
    info = load_camera_info(out)
    assert abs(info.fx / K_TRUE[0, 0] - 1) < 0.005 and abs(info.fy / K_TRUE[1, 1] - 1) < 0.005
    assert abs(info.cx - K_TRUE[0, 2]) < 2 and abs(info.cy - K_TRUE[1, 2]) < 2  # [px]
    assert abs(info.D[0] - D_TRUE[0]) < 0.01 and info.D[4] == 0.0


def test_charuco_rejections_and_bad_input(tmp_path, capsys, views_dir):
    folder = tmp_path / "mixed"
    folder.mkdir()
    for name in ("view00.png", "view01.png", "view02.png", "view04.png"):
        (folder / name).symlink_to(views_dir / name)
    (folder / "view00_copy.png").symlink_to(views_dir / "view00.png")
    cv2.imwrite(str(folder / "grey.png"), np.full((480, 640), 128, np.uint8))
    base = ["calibrate", "intrinsics", "--images", str(folder), "--charuco", "--board", "8x6", "--square", "0.025"]
    rc = main([*base, "--marker", "0.018"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "frames: 6 read, 4 used, 2 rejected" in err
    assert "rejected grey.png: no board" in err
    assert "rejected view00_copy.png: duplicate view (mean corner move 0.00 px from view00.png" in err
    assert out.startswith("image_width: 640")
    out_file = tmp_path / "never.yaml"
    for argv, word in ((["--marker", "0.03"], "--marker: must be > 0 m and smaller than --square 0.025 m"),
                       ([], "--marker: required with --charuco"),
                       (["--marker", "0.018", "--dictionary", "DICT_9X9_1"], "--dictionary: 'DICT_9X9_1' is not"),
                       (["--marker", "0.018", "--dictionary", "DICT_4X4_50", "--board", "12x12"],
                        "--board: 12x12 needs 72 markers, DICT_4X4_50 has 50"),
                       (["--marker", "0.018", "--board", "2x6"], "--board: 2x6 has a side below 3 squares"),
                       (["--marker", "0.018", "--dictionary", "DICT_6X6_250"],
                        "no usable 8x6 ChArUco DICT_6X6_250 board in 6 frame(s)")):
        rc = main([*base, *argv, "--out", str(out_file)])
        _, err = capsys.readouterr()
        assert rc == 2 and word in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert not out_file.exists()
    rc = main(["calibrate", "intrinsics", "--images", str(folder), "--board", "9x6", "--square", "0.02",
               "--marker", "0.01"])
    err = capsys.readouterr().err
    assert rc == 2 and "--marker, --legacy-pattern: only with --charuco" in err
