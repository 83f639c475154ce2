"""fovcam calibrate intrinsics on OpenCV's real left01–14 set: agreement with OpenCV's own calibrateCamera,
the ROS camera_info file it writes, frame rejection, and bad input."""

import re
import shutil

import cv2
import numpy as np
import pytest
import yaml

from controller.cli import main
from controller.rig.camera_info import dump_camera_info, load_camera_info
from tests.calibration.opencv_data import link_images, opencv_doc_left_images

SQUARE_M = 0.025


@pytest.fixture(scope="module")
def left_images():
    return opencv_doc_left_images()


def _opencv_reference(paths):
    """OpenCV's calibration sample, written out: corners, sub-pixel refinement, calibrateCamera."""
    obj = np.zeros((54, 3), np.float32)
    obj[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * SQUARE_M
    objs, imgs = [], []
    for p in paths:
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCorners(g, (9, 6), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        assert ok, p
        c = cv2.cornerSubPix(g, c, (11, 11), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3))
        objs.append(obj)
        imgs.append(c)
    rms, K, D, _, _ = cv2.calibrateCamera(objs, imgs, (640, 480), None, None)
    return rms, K, D.ravel()


def _run(capsys, *argv):
    rc = main(["calibrate", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _assert_bad(rc, out, err, *words):
    assert rc == 2
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for w in words:
        assert w in err, err


def test_left_set_agrees_with_opencv_and_writes_ros_camera_info(tmp_path, capsys, left_images):
    folder = link_images(left_images, tmp_path / "left")
    out_file = tmp_path / "left.yaml"
    rc, out, err = _run(capsys, "intrinsics", "--images", str(folder), "--board", "9x6", "--square", str(SQUARE_M),
                        "--out", str(out_file), "--camera-name", "opencv_left")
    assert rc == 0, err
    assert "frames: 13 read, 13 used, 0 rejected; image 640x480 px" in out
    assert len(re.findall(r"left\d\d\.jpg: RMS \d+\.\d+ px", out)) == 13
    assert re.search(r"coverage: corners in \d+/12 cells", out)
    rms_printed = float(re.search(r"RMS reprojection error: (\d+\.\d+) px over 13 views \(702 corners\)", out)[1])

    rms, K, D = _opencv_reference(left_images)
    info = load_camera_info(out_file)
    for ours, ref in ((info.fx, K[0, 0]), (info.fy, K[1, 1]), (info.cx, K[0, 2]), (info.cy, K[1, 2])):
        assert abs(ours - ref) <= 0.005 * abs(ref)
    assert abs(rms_printed - rms) <= 0.01
    np.testing.assert_allclose(info.D, D, atol=1e-3)
    assert 530 < info.fx < 542 and 0.35 < rms < 0.45  # the well-known figures of this set

    # ROS-style parse: the keys, {rows, cols, data} with rows*cols numbers, plumb_bob with 5 coefficients
    doc = yaml.safe_load(out_file.read_text())
    assert doc["image_width"] == 640 and doc["image_height"] == 480 and doc["camera_name"] == "opencv_left"
    assert doc["distortion_model"] == "plumb_bob"
    for key, shape in (("camera_matrix", (3, 3)), ("distortion_coefficients", (1, 5)),
                       ("rectification_matrix", (3, 3)), ("projection_matrix", (3, 4))):
        assert (doc[key]["rows"], doc[key]["cols"]) == shape and len(doc[key]["data"]) == shape[0] * shape[1]
        assert all(isinstance(x, float) for x in doc[key]["data"])
    assert doc["rectification_matrix"]["data"] == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    np.testing.assert_allclose(np.reshape(doc["camera_matrix"]["data"], (3, 3)), K, rtol=5e-3)
    P = np.reshape(doc["projection_matrix"]["data"], (3, 4))
    P_ref, _ = cv2.getOptimalNewCameraMatrix(info.K, info.D, (640, 480), 0.0)
    np.testing.assert_allclose(P[:, :3], P_ref, rtol=1e-9)
    assert np.all(P[:, 3] == 0)
    # round trip: the reader's view of the file writes the same text back
    assert dump_camera_info(info) == out_file.read_text()

    rc, out, err = _run(capsys, "check", str(out_file))
    assert rc == 0 and f"fx {info.fx:.6g}" in out and "plumb_bob" in out


def test_yaml_to_stdout_without_out(tmp_path, capsys, left_images):
    folder = link_images(left_images[:5], tmp_path / "five")
    rc, out, err = _run(capsys, "intrinsics", "--images", str(folder), "--board", "9x6", "--square", "0.025",
                        "--radial", "2")
    assert rc == 0, err
    assert "frames: 5 read, 5 used" in err and "RMS reprojection error" in err
    doc = yaml.safe_load(out)
    assert doc["distortion_coefficients"]["data"][4] == 0.0  # --radial 2
    assert doc["distortion_coefficients"]["data"][1] != 0.0
    assert list(tmp_path.iterdir()) == [folder]
    # a narrow field's model: k1 only, no tangential terms, the principal point at the image centre
    rc, out, err = _run(capsys, "intrinsics", "--images", str(folder), "--board", "9x6", "--square", "0.025",
                        "--radial", "1", "--zero-tangent", "--fix-principal-point")
    assert rc == 0, err
    doc = yaml.safe_load(out)
    k1, *rest = doc["distortion_coefficients"]["data"]
    assert -0.35 < k1 < -0.15 and rest == [0.0, 0.0, 0.0, 0.0]
    K = doc["camera_matrix"]["data"]
    assert (K[2], K[5]) == (319.5, 239.5)  # OpenCV's centre of a 640x480 image, (w - 1) / 2, (h - 1) / 2


def test_blurred_and_duplicate_frames_are_rejected_with_reasons(tmp_path, capsys, left_images):
    folder = link_images(left_images[:4], tmp_path / "mixed")
    shutil.copy(left_images[0], folder / "left01_again.jpg")
    g = cv2.imread(str(left_images[4]), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(folder / "left05_blurred.png"), cv2.GaussianBlur(g, (0, 0), 4))
    cv2.imwrite(str(folder / "empty.png"), np.full((480, 640), 128, np.uint8))
    rc, out, err = _run(capsys, "intrinsics", "--images", str(folder), "--board", "9x6", "--square", "0.025",
                        "--out", str(tmp_path / "cam.yaml"))
    assert rc == 0, err
    assert "frames: 7 read, 4 used, 3 rejected" in out
    assert re.search(r"rejected left01_again\.jpg: duplicate view \(mean corner move 0\.00 px from left01\.jpg", out)
    assert re.search(r"rejected left05_blurred\.png: blurred \(edge width 1\d\.\d\d px > 5 px\)", out)
    assert "rejected empty.png: no board" in out


def test_video_input_every_frame_and_duplicates(tmp_path, capsys, left_images):
    video = tmp_path / "board.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 480))
    assert writer.isOpened()
    for p in left_images[:6]:
        frame = cv2.imread(str(p))
        for _ in range(3):  # a still board: three frames of each view
            writer.write(frame)
    writer.release()
    rc, out, err = _run(capsys, "intrinsics", "--images", str(video), "--board", "9x6", "--square", "0.025",
                        "--out", str(tmp_path / "cam.yaml"))
    assert rc == 0, err
    assert "frames: 18 read, 6 used, 12 rejected" in out and out.count("duplicate view") == 12
    rc, out, err = _run(capsys, "intrinsics", "--images", str(video), "--board", "9x6", "--square", "0.025",
                        "--step", "3", "--out", str(tmp_path / "cam3.yaml"))
    assert rc == 0 and "frames: 6 read, 6 used, 0 rejected" in out


def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, left_images):
    good = link_images(left_images[:4], tmp_path / "good")
    out_file = tmp_path / "out.yaml"
    base = ["intrinsics", "--board", "9x6", "--square", "0.025", "--out", str(out_file)]

    broken = link_images(left_images[:3], tmp_path / "broken")
    (broken / "left99.jpg").write_bytes(b"not a jpeg")
    _assert_bad(*_run(capsys, *base, "--images", str(broken)), "left99.jpg", "cannot read as an image")
    _assert_bad(*_run(capsys, *base, "--images", str(tmp_path / "nowhere")), "--images", "no such folder")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("x")
    _assert_bad(*_run(capsys, *base, "--images", str(tmp_path / "notes")), "--images", "no image files")
    _assert_bad(*_run(capsys, "intrinsics", "--images", str(good), "--board", "10x7", "--square", "0.025",
                      "--out", str(out_file)), "no usable 10x7 board in 4 frame(s)", "no board")
    for square in ("0", "-0.01", "nan"):
        _assert_bad(*_run(capsys, "intrinsics", "--images", str(good), "--board", "9x6", "--square", square,
                          "--out", str(out_file)), "--square", "> 0 m")
    _assert_bad(*_run(capsys, "intrinsics", "--images", str(good), "--board", "9by6", "--square", "0.025",
                      "--out", str(out_file)), "--board", "COLSxROWS")
    _assert_bad(*_run(capsys, "intrinsics", "--images", str(good), "--board", "9x2", "--square", "0.025",
                      "--out", str(out_file)), "--board", "below 3")
    _assert_bad(*_run(capsys, *base, "--images", str(good), "--max-edge-width", "0"), "--max-edge-width")
    _assert_bad(*_run(capsys, *base, "--images", str(good), "--step", "0"), "--step")
    two = link_images(left_images[:2], tmp_path / "two")
    _assert_bad(*_run(capsys, *base, "--images", str(two)), "2 usable board view(s)", "at least 3")
    assert not out_file.exists()
    _assert_bad(*_run(capsys, *base[:-1], str(tmp_path / "no_dir" / "x.yaml"), "--images", str(good)),
                "cannot write")


def test_check_rejects_wrong_matrix_sizes(tmp_path, capsys):
    good = load_camera_info("rigs/cameras/paper_camera_info.yaml")
    text = dump_camera_info(good)
    cases = {
        "camera_matrix": ("camera_matrix:\n  rows: 3\n  cols: 3", "camera_matrix:\n  rows: 2\n  cols: 3",
                          "is 2×3, expected 3×3"),
        "projection_matrix": ("projection_matrix:\n  rows: 3\n  cols: 4", "projection_matrix:\n  rows: 3\n  cols: 3",
                              "is 3×3, expected 3×4"),
        "distortion_coefficients": ("cols: 5\n  data: [0.0, 0.0, 0.0, 0.0, 0.0]", "cols: 4\n  data: [0.0, 0.0, 0.0, 0.0]",
                                    "plumb_bob needs 1×5"),
    }
    for key, (old, new, what) in cases.items():
        assert old in text
        bad = tmp_path / f"bad_{key}.yaml"
        bad.write_text(text.replace(old, new))
        _assert_bad(*_run(capsys, "check", str(bad)), key, what)
