"""fovcam calibrate handeye --run: a recording made with the product's Recorder (board views rendered
through the true camera mount at robot poses reached by IK, joint states, moves between the poses)
gives back the true mount within 1 mm and 0.2°, written into the rig file."""

import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from controller.calibration.board import Chessboard
from controller.calibration.handeye import OPENCV_TO_RIG
from controller.calibration.sim_board import render_board_views
from controller.cli import main
from controller.foxglove.view import joint_states
from controller.kinematics import dq
from controller.kinematics.axes import OPTICAL_AXIS
from controller.kinematics.chain import pose_from_xyz_rpy
from controller.kinematics.ik import IKError, solve_position_axis
from controller.kinematics.platform import make_platform
from controller.rig.rig_file import load_rig
from controller.runtime.recording import Recorder

REPO = Path(__file__).resolve().parents[2]
K = np.array([[800.0, 0.0, 322.0], [0.0, 806.0, 238.0], [0.0, 0.0, 1.0]])
D = np.array([-0.2, 0.05, 0.001, -0.0005, 0.0])
SIZE = (640, 480)
BOARD = Chessboard(9, 6, 0.015)
HOME = np.deg2rad([0.0, 0.0, 0.0, 30.0, 100.0, 0.0, 50.0, 0.0])  # stage, rail, DENSO's HOME_POSE
# the true mount: the paper rig's nominal camera effector (0.075 m on +k, 180° about x) off by mm and degrees
TRUE_EFFECTOR = np.array([0.003, -0.002, 0.079, np.pi + np.deg2rad(1.5), np.deg2rad(-1.0), np.deg2rad(2.0)])


def _rt(x):
    return dq.rotation_matrix(dq.rotation(x)), dq.vec3(dq.translation(x))


def _robot_poses(n=15, seed=4):
    """R2's joints (n, 8) looking at a fixed board from 0.3-0.4 m, 10-25° off its normal, rolled ±30°,
    and each view's board → OpenCV camera pose."""
    r2 = make_platform().r2
    a_true = np.array(r2.a_nominal)
    a_true[-6:] = TRUE_EFFECTOR
    R0, t0 = _rt(r2.chain.fkm(HOME, a_true))
    axis0 = R0 @ OPTICAL_AXIS
    centre = t0 + 0.35 * axis0
    R_bw = R0 @ OPENCV_TO_RIG @ cv2.Rodrigues(np.array([np.deg2rad(15.0), 0.0, 0.0]))[0]  # board → world
    centre_b = np.array([(BOARD.cols - 1) / 2, (BOARD.rows - 1) / 2, 0.0]) * BOARD.square_m
    t_bw = centre - R_bw @ centre_b
    rng = np.random.default_rng(seed)
    qs, board_cam = [], []
    while len(qs) < n:
        tilt, az = np.deg2rad(rng.uniform(10, 25)), rng.uniform(0, 2 * np.pi)
        perp = np.cross(axis0, [0.0, 0.0, 1.0])
        perp /= np.linalg.norm(perp)
        perp = cv2.Rodrigues(axis0 * az)[0] @ perp
        u = cv2.Rodrigues(perp * tilt)[0] @ -axis0  # board → camera direction
        try:
            q = solve_position_axis(r2.chain, a_true, HOME, centre + rng.uniform(0.3, 0.4) * u, OPTICAL_AXIS, -u,
                                    r2.q_min, r2.q_max, iterations=3000, tol=1e-12)
        except IKError:
            continue
        q[7] += np.deg2rad(rng.uniform(-30, 30))  # the last joint rolls the camera about its axis
        Rc, tc = _rt(r2.chain.fkm(q, a_true))
        Rc = Rc @ OPENCV_TO_RIG  # the rig's optical frame (axis −k) → OpenCV's (axis +z)
        R_bc, t_bc = Rc.T @ R_bw, Rc.T @ (t_bw - tc)
        px, _ = cv2.projectPoints(BOARD.object_points().astype(np.float64), cv2.Rodrigues(R_bc)[0], t_bc, K, D)
        px = px.reshape(-1, 2)
        if px.min() < 20 or px[:, 0].max() > SIZE[0] - 20 or px[:, 1].max() > SIZE[1] - 20:
            continue
        qs.append(q)
        board_cam.append((cv2.Rodrigues(R_bc)[0].ravel(), t_bc))
    return np.array(qs), board_cam


def _jpeg(img) -> bytes:
    return cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """runs/handeye.mcap: per pose a 1 s move (joint states at 50 Hz, frames at 10 Hz showing the last
    view) and a 0.5 s hold (five frames of the view)."""
    qs, board_cam = _robot_poses()
    images = [_jpeg(im) for im in render_board_views(BOARD, K, D, SIZE, board_cam)]
    d = tmp_path_factory.mktemp("runs")
    rec = Recorder(d, run_id="handeye")
    t, q_prev, last = 0.0, HOME, images[0]  # from HOME to the first pose, then from pose to pose
    q1 = np.zeros(8)
    for q, jpeg in zip(qs, images, strict=True):
        for k in range(50):  # the move: joint states every 20 ms, a (stale) frame every 100 ms
            s = (k + 1) / 50
            qk = q_prev + (q - q_prev) * (3 * s * s - 2 * s ** 3)
            qd = (q - q_prev) * 6 * s * (1 - s)
            rec.write("/joint_states", t, joint_states(t, np.concatenate([q1, qk]), np.concatenate([q1, qd])))
            if k % 5 == 2:
                rec.image(t + 0.003, last, *SIZE)
            t += 0.02
        for k in range(25):  # the hold
            rec.write("/joint_states", t, joint_states(t, np.concatenate([q1, q]), np.zeros(16)))
            if k % 5 == 2:
                rec.image(t + 0.004, jpeg, *SIZE)
            t += 0.02
        q_prev, last = q, jpeg
    rec.finish()
    return d, len(qs)


def _camera_info(path: Path) -> Path:
    from controller.kinematics.camera import Intrinsics
    from controller.rig.camera_info import camera_info_from_intrinsics, write_camera_info

    write_camera_info(camera_info_from_intrinsics(Intrinsics(width=640, height=480, fx=K[0, 0], fy=K[1, 1], cx=K[0, 2],
                                                             cy=K[1, 2], fov_width=400, fov_height=300,
                                                             distortion=tuple(D)), "sim"), path)
    return path


def _rig_copy(tmp_path) -> Path:
    for sub in ("robots", "cameras"):
        shutil.copytree(REPO / "rigs" / sub, tmp_path / sub)
    text = (REPO / "rigs" / "paper.toml").read_text()
    (tmp_path / "paper.toml").write_text(text.replace('"../controller/', f'"{REPO}/controller/'))
    return tmp_path / "paper.toml"


def test_handeye_from_a_recording_recovers_the_mount_and_writes_the_rig(tmp_path, capsys, recording):
    runs, n = recording
    cam = _camera_info(tmp_path / "cam.yaml")
    rig = _rig_copy(tmp_path / "rig")
    before = rig.read_text().splitlines()
    rc = main(["calibrate", "handeye", "--run", "handeye", "--runs-dir", str(runs), "--intrinsics", str(cam),
               "--board", "9x6", "--square", "0.015", "--write-rig", str(rig)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert f"views: {n} used, {n * 14} left out" in out  # per pose: 10 frames moving, 4 of the same pose
    assert len(re.findall(r"left out t=\S+: moving \(joint speed", out)) == n * 10
    assert len(re.findall(r"left out t=\S+: same pose as t=", out)) == n * 4
    truth = pose_from_xyz_rpy(TRUE_EFFECTOR)
    for m in ("Tsai", "Park", "Daniilidis"):
        row = re.search(rf"^{m}\s.*$", out, re.M)[0].split()[1:7]
        x = pose_from_xyz_rpy(np.concatenate([np.array(row[:3], float) / 1e3, np.deg2rad(np.array(row[3:], float))]))
        _assert_close(x, truth, 1e-3 + 1e-6, 0.2)  # printed to 1 µm and 0.001°
    after = rig.read_text().splitlines()
    changed = [i for i, (a, b) in enumerate(zip(before, after, strict=True)) if a != b]
    assert len(changed) == 1 and after[changed[0]].startswith("effector = { translation_m = [")
    assert "fovcam calibrate handeye (Park) from handeye" in after[changed[0]]
    _assert_close(pose_from_xyz_rpy(load_rig(rig).r2.effector), truth, 1e-3, 0.2)
    assert main(["calibrate", "handeye", "--run", str(runs / "handeye.mcap"), "--intrinsics", str(cam), "--board",
                 "9x6", "--square", "0.015", "--method", "Tsai", "--write-rig", str(rig)]) == 0
    capsys.readouterr()
    line = rig.read_text().splitlines()[changed[0]]  # the new note replaces the first, the rig's own comment stays
    assert line.count("fovcam calibrate handeye") == 1 and "(Tsai) from" in line and "-k = flange +k" in line


def _assert_close(x, truth, t_tol_m, r_tol_deg):
    R, t = _rt(x)
    R0, t0 = _rt(truth)
    assert np.linalg.norm(t - t0) < t_tol_m
    assert np.rad2deg(np.linalg.norm(cv2.Rodrigues(R0.T @ R)[0])) < r_tol_deg


def test_handeye_run_bad_input(tmp_path, capsys, recording):
    runs, _ = recording
    _camera_info(tmp_path / "cam.yaml")
    empty = Recorder(tmp_path, run_id="nocamera")
    empty.write("/joint_states", 0.0, joint_states(0.0, np.zeros(16), np.zeros(16)))
    empty.finish()
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    rig = _rig_copy(tmp_path / "rig")
    text = rig.read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("effector = { translation_m = [0.0, 0.0, 0.075]"))
    table = tmp_path / "rig" / "table.toml"  # the effector as a [branches.camera.effector] table
    table.write_text(text.replace(line + "\n", "") + "\n[branches.camera.effector]\ntranslation_m = [0.0, 0.0, 0.075]\n"
                     "euler_xyz_deg = [180.0, 0.0, 0.0]\n")
    table_text = table.read_text()
    load_rig(table)  # a valid rig, only not one the writer edits
    base = ["calibrate", "handeye", "--board", "9x6", "--square", "0.015"]
    for argv, word in ((["--run", "nope", "--runs-dir", str(runs), "--rig", str(rig)], "--run: no run 'nope' in"),
                       (["--run", "nocamera", "--runs-dir", str(tmp_path), "--rig", str(rig)],
                        "0 camera frame(s) and 1 joint state(s)"),
                       (["--run", str(tmp_path / "junk.mcap"), "--rig", str(rig)], "not an MCAP run"),
                       (["--run", "handeye", "--runs-dir", str(runs)], "--intrinsics: required without --rig"),
                       (["--run", "handeye", "--runs-dir", str(runs), "--rig", str(rig)],
                        "--run: t=1.044 is 640x480 px, the camera_info"),  # the rig's camera is 1920x1080
                       (["--run", "handeye", "--runs-dir", str(runs), "--intrinsics", str(tmp_path / "cam.yaml"),
                         "--write-rig", str(table)], "no one-line [branches.camera] effector = {...}"),
                       (["--run", "handeye", "--runs-dir", str(runs), "--write-rig", str(tmp_path / "none.toml")],
                        "--write-rig:"),
                       (["--run", "handeye", "--runs-dir", str(runs), "--rig", str(rig), "--max-dt", "0"],
                        "--max-dt: must be > 0 s")):
        rc = main([*base, *argv])
        err = capsys.readouterr().err
        assert rc == 2 and word in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)
    assert rig.read_text() == text and table.read_text() == table_text
    assert sorted(p.name for p in (tmp_path / "rig").iterdir()) == ["cameras", "paper.toml", "robots", "table.toml"]
