"""Rig TOML files: rigs/paper.toml reproduces make_platform(), the composition rules, and bad files."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.control.trajectory import CIRCLE_CENTER, Workspace
from controller.kinematics import camera, dq
from controller.kinematics.chain import DHChain, pose_from_xyz_rpy
from controller.kinematics.platform import TIP_CIRCLE_RADIUS, make_platform, parameter_bounds
from controller.rig import (
    RigFileError,
    intrinsics_from_rig,
    load_rig,
    make_platform_from_rig,
    parameter_bounds_from_rig,
)

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "rigs" / "paper.toml"
WEIGHTS = ROOT / "controller" / "tracker" / "weights" / "lite.pt"


def _sign(x, ref) -> float:
    return 1.0 if np.abs(x - ref).max() <= np.abs(x + ref).max() else -1.0


# -- the paper's rig is today's platform -----------------------------------------------------------
def test_paper_rig_is_make_platform():
    rig = load_rig(PAPER)
    ours, ref = make_platform_from_rig(rig), make_platform()
    assert (ours.stage_radius, ours.stage_top_z) == (ref.stage_radius, ref.stage_top_z)
    for b, r in zip(ours.branches, ref.branches, strict=True):
        assert b.name == r.name and b.chain.n == r.chain.n == 8
        assert np.array_equal(b.chain.joint_types, r.chain.joint_types)
        for f in ("theta", "d", "a", "alpha"):  # bit for bit
            assert np.array_equal(getattr(b.chain, f), getattr(r.chain, f)), f
        for f in ("a_nominal", "q_min", "q_max"):  # bit for bit: base, DH table, effector
            assert np.array_equal(getattr(b, f), getattr(r, f)), f
        # COBOTTA velocities: cobotta.json's deg/s · π/180 is within 1 ulp of platform.py's rad/s
        np.testing.assert_allclose(b.q_dot_max, r.q_dot_max, rtol=0, atol=1e-15)
        assert b.points == r.points
        assert not b.a_nominal.flags.writeable
    np.testing.assert_array_equal(ours.a_nominal, ref.a_nominal)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(ref.q_min, ref.q_max)
        for i, (b, r) in enumerate(zip(ours.branches, ref.branches, strict=True)):
            qi = q[8 * i: 8 * i + 8]
            assert np.array_equal(b.chain.fkm(qi, b.a_nominal), r.chain.fkm(qi, r.a_nominal))
            for k in range(8):
                assert np.array_equal(b.chain.fkm(qi, b.a_nominal, to_link=k), r.chain.fkm(qi, r.a_nominal, to_link=k))


def test_paper_rig_camera_bounds_workspace():
    rig = load_rig(PAPER)
    assert intrinsics_from_rig(rig) == camera.DEFAULT_INTRINSICS
    c = rig.camera
    assert c.view == camera.DEFAULT_VIEW  # the paper's θ_safe and focus band, bit for bit
    assert c.tracker_weights.resolve() == WEIGHTS
    # the paper's hardware: ROS 2 robots and camera (the twin plays them; --sim ignores both)
    assert c.source_kind == rig.driver_kind == "ros2" and c.source.compressed
    assert c.source.key == "camera/image_raw/compressed"
    assert rig.driver.state_keys == ("r1/joint_states", "r2/joint_states") and rig.driver.stale_s == 0.05
    assert rig.driver.branches[1].joints == tuple(f"r2_joint{i}" for i in range(1, 9))
    lo, hi = parameter_bounds_from_rig(rig)
    lo_ref, hi_ref = parameter_bounds(make_platform())
    assert np.array_equal(lo, lo_ref) and np.array_equal(hi, hi_ref)
    w, ref = rig.workspace, Workspace()
    assert (w.center_xy_m, w.radius_m, w.z_min_m, w.z_max_m) == (ref.center_xy, ref.radius_m, ref.z_min_m,
                                                                  ref.z_max_m)
    assert (*w.center_xy_m, w.circle_z_m) == CIRCLE_CENTER and w.circle_radius_m == TIP_CIRCLE_RADIUS


# -- a copy of the paper's rig in tmp_path, edited ---------------------------------------------------
@pytest.fixture
def rig_dir(tmp_path):
    """tmp_path/rigs with the paper's rig, robots and camera (tracker weights by absolute path), as a
    simulated rig: ``[driver]`` and ``[camera.source]`` of kind ``sim`` (the tests edit them from there)."""
    d = tmp_path / "rigs"
    shutil.copytree(ROOT / "rigs" / "robots", d / "robots")
    shutil.copytree(ROOT / "rigs" / "cameras", d / "cameras")
    text = PAPER.read_text().replace('"../controller/tracker/weights/lite.pt"', json.dumps(str(WEIGHTS)))
    text = text[:text.index("[driver]")] + '[driver]\nkind = "sim"\n'  # [driver] is the file's last section
    i, j = text.index("[camera.source]"), text.index("[stage]")
    text = text[:i] + '[camera.source]\nkind = "sim"\n\n' + text[j:]
    (d / "paper.toml").write_text(text)
    return d


def _edit(path: Path, *edits: tuple[str, str]) -> None:
    text = path.read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    path.write_text(text)


def test_relative_paths_resolve_against_the_rig_file(rig_dir, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path / "..")
    rig = load_rig(rig_dir / "paper.toml")
    assert rig.r1.robot.path == rig_dir / "robots" / "cobotta.json"
    assert rig.camera.info.path == rig_dir / "cameras" / "paper_camera_info.yaml"


def test_dq_base_and_radian_angles_give_the_same_platform(rig_dir):
    x = pose_from_xyz_rpy([0, 0, 0, 0, 0, np.pi])
    _edit(rig_dir / "paper.toml",
          ('base = { translation_m = [0.0, 0.0, 0.0], euler_xyz_deg = [0.0, 0.0, 180.0] }',
           f'base = {{ dq = {json.dumps(x.tolist())} }}'),
          ("mount = { yaw_deg = -90.0, z_m = 0.0 }", f"mount = {{ yaw_rad = {-np.pi / 2!r}, z_m = 0.0 }}"))
    ours, ref = make_platform_from_rig(load_rig(rig_dir / "paper.toml")), make_platform()
    q = np.random.default_rng(3).uniform(ref.q_min, ref.q_max)
    for i, (b, r) in enumerate(zip(ours.branches, ref.branches, strict=True)):
        x, x_ref = b.chain.fkm(q[8 * i: 8 * i + 8], b.a_nominal), r.chain.fkm(q[8 * i: 8 * i + 8], r.a_nominal)
        assert np.abs(_sign(x, x_ref) * x - x_ref).max() < 1e-12


def test_arm_frames_compose_as_base_prefix_mount_reference_arm_effector(rig_dir):
    """An arm file with its own reference_frame (Rz·Tz, folded) and effector (composed)."""
    ref_frame = pose_from_xyz_rpy([0, 0, 0.05, 0, 0, 0.3])
    arm_eff = pose_from_xyz_rpy([0.01, -0.02, 0.03, 0.1, 0.2, -0.3])
    doc = json.loads((rig_dir / "robots" / "cobotta.json").read_text())
    doc["reference_frame"], doc["effector"] = ref_frame.tolist(), arm_eff.tolist()
    (rig_dir / "robots" / "framed.json").write_text(json.dumps(doc))
    _edit(rig_dir / "paper.toml", ('robot = "robots/cobotta.json"', 'robot = "robots/framed.json"'))
    rig = load_rig(rig_dir / "paper.toml")
    b, spec = make_platform_from_rig(rig).r1, rig.r1
    arm = spec.robot
    prefix = DHChain([j.theta for j in spec.prefix], [j.d for j in spec.prefix], [j.a for j in spec.prefix],
                     [j.alpha for j in spec.prefix], [j.joint_type for j in spec.prefix])
    mount = pose_from_xyz_rpy([0, 0, spec.mount_z, 0, 0, spec.mount_yaw])
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = rng.uniform(b.q_min, b.q_max)
        x_prefix = prefix.fkm(q[:2], prefix.parameters(base=spec.base))
        x_arm = arm.chain.fkm(q[2:], arm.chain.parameters())  # DH rows only
        x_ref = dq.mul(dq.mul(dq.mul(dq.mul(x_prefix, mount), ref_frame), x_arm),
                       dq.mul(arm_eff, pose_from_xyz_rpy(spec.effector)))
        x = b.chain.fkm(q, b.a_nominal)
        assert np.abs(_sign(x, x_ref) * x - x_ref).max() < 1e-12


def test_cli_check(rig_dir, capsys):
    assert main(["rig", "check", str(rig_dir / "paper.toml")]) == 0
    out = capsys.readouterr().out
    assert "rig 'paper'" in out and "ok" in out and "R1 (drill): 8 joints RPRRRRRR" in out
    _edit(rig_dir / "paper.toml", ('kind = "sim"\n', 'kind = "webcam"\n'))
    assert main(["rig", "check", str(rig_dir / "paper.toml")]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.count("\n") == 1 and "Traceback" not in cap.err
    assert cap.err.startswith(f"{rig_dir / 'paper.toml'}: camera.source.kind: 'webcam' is not a known")


# -- bad rig files: one line naming the file and the key ---------------------------------------------
def _bad_robot(d: Path) -> None:
    doc = json.loads((d / "robots" / "cobotta.json").read_text())
    doc["theta"] = doc["theta"][:5]
    (d / "robots" / "bad.json").write_text(json.dumps(doc))


def _bad_camera_info(d: Path) -> None:
    text = (d / "cameras" / "paper_camera_info.yaml").read_text()
    text = text.replace("0.0, 960.0, 0.0, 39064.10429223319, 540.0, 0.0, 0.0, 1.0]", "0.0, 960.0, 0.0, 39064.1, 540.0, 0.0, 0.0]")
    (d / "cameras" / "bad.yaml").write_text(text)


def _distorted(d: Path) -> None:
    text = (d / "cameras" / "paper_camera_info.yaml").read_text()  # a model the controller does not have
    (d / "cameras" / "bad.yaml").write_text(text.replace("plumb_bob", "equidistant").replace(
        "cols: 5\n  data: [0.0, 0.0, 0.0, 0.0, 0.0]", "cols: 4\n  data: [0.1, 0.0, 0.0, 0.0]"))


CAM = '[branches.camera]\nrobot = "robots/cobotta.json"'
BAD = {  # case: (edits, extra files, key path, what)
    "missing_key": ([("focus_band_m = 0.005\n", "")], None, "camera.focus_band_m", "missing"),
    "missing_section": ([("[stage]\nradius_m = 0.05  # a 10 cm mouse / egg holder\ntop_z_m = 0.10\n", "")],
                        None, "stage", "missing"),
    "wrong_type": ([("fov_width_px = 1150", 'fov_width_px = "1150"')], None, "camera.fov_width_px",
                   "expected an integer, got a string"),
    "unknown_key": ([("focus_band_m = 0.005\n", "focus_band_m = 0.005\nfocus_bandwidth_m = 0.005\n")], None,
                    "camera.focus_bandwidth_m", "unknown key"),
    "unknown_section": ([("[driver]", "[drivers]\nkind = 'sim'\n\n[driver]")], None, "drivers", "unknown key"),
    "wrong_length": ([("offset_m = [0.0, 0.0, -0.03]", "offset_m = [0.0, -0.03]")], None,
                     "branches.drill.points[3].offset_m", "has 2 entries, expected 3"),
    "missing_robot_file": ([(CAM, CAM.replace("cobotta", "nope"))], None, "branches.camera.robot",
                           "robots/nope.json: no such file"),
    "malformed_robot_file": ([(CAM, CAM.replace("cobotta", "bad"))], _bad_robot, "branches.camera.robot",
                             "robots/bad.json: key 'd': has 6 entries, 'theta' has 5"),
    "missing_intrinsics_file": ([("cameras/paper_camera_info.yaml", "cameras/nope.yaml")], None,
                                "camera.intrinsics", "cameras/nope.yaml: no such file"),
    "malformed_camera_info": ([("cameras/paper_camera_info.yaml", "cameras/bad.yaml")], _bad_camera_info,
                              "camera.intrinsics", "key 'camera_matrix.data': has 8 numbers, rows × cols = 9"),
    "distortion": ([("cameras/paper_camera_info.yaml", "cameras/bad.yaml")], _distorted, "camera.intrinsics",
                   "key 'distortion_model': 'equidistant': the controller's camera model is plumb_bob"),
    "non_unit_dq": ([("base = { translation_m = [0.0, 0.0, 0.0], euler_xyz_deg = [0.0, 0.0, 0.0] }",
                      "base = { dq = [1.0, 0.1, 0, 0, 0, 0, 0, 0] }")], None, "branches.drill.base.dq",
                    "not a unit dual quaternion"),
    "dq_and_euler": ([("base = { translation_m = [0.0, 0.0, 0.0], euler_xyz_deg = [0.0, 0.0, 0.0] }",
                       "base = { dq = [1, 0, 0, 0, 0, 0, 0, 0], translation_m = [0.0, 0.0, 0.0] }")], None,
                     "branches.drill.base.translation_m", "give either dq or translation_m"),
    "inverted_limits": ([("q_min_m = -0.10\nq_max_m = 0.10", "q_min_m = 0.10\nq_max_m = -0.10")], None,
                        "branches.drill.prefix[1].q_max_m", "= -0.1 is below q_min_m = 0.1: limits inverted"),
    "unknown_driver": ([('[driver]\nkind = "sim"', '[driver]\nkind = "ros1"')], None, "driver.kind",
                       "'ros1' is not a known driver kind; allowed: 'sim', 'ros2'"),
    "unknown_joint_type": ([('type = "prismatic"', 'type = "spherical"')], None, "branches.drill.prefix[1].type",
                           "'spherical' is not a known joint type"),
    "deg_and_rad": ([("alpha_deg = -90.0\n", "alpha_deg = -90.0\nalpha_rad = -1.5\n")], None,
                    "branches.drill.prefix[0].alpha_deg", "give one of alpha_rad or alpha_deg, not both"),
    "frame_out_of_range": ([("frame = 7", "frame = 8")], None, "branches.drill.points[2].frame",
                           "expected a frame index 0..7"),
    "fov_too_wide": ([("fov_width_px = 1150", "fov_width_px = 2000")], None, "camera.fov_width_px",
                     "exceeds the image (1920 px"),
    "missing_weights": ([(json.dumps(str(WEIGHTS)), '"nope.pt"')], None, "camera.tracker_weights", "no such file"),
    "negative_prior": ([("dh_length_m = 0.5e-3", "dh_length_m = -0.5e-3")], None,
                       "branches.drill.prior.dh_length_m", "must be >= 0"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_rig_file(rig_dir, case):
    edits, extra, key, what = BAD[case]
    path = rig_dir / "paper.toml"
    _edit(path, *edits)
    if extra:
        extra(rig_dir)
    with pytest.raises(RigFileError) as e:
        load_rig(path)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: {key}: "), msg
    assert what in msg, msg


def test_not_a_rig_file(tmp_path):
    with pytest.raises(RigFileError, match=r"nope\.toml: no such file$"):
        load_rig(tmp_path / "nope.toml")
    (tmp_path / "x.toml").write_text("[rig\nname = 1")
    with pytest.raises(RigFileError, match=r"x\.toml: not TOML: "):
        load_rig(tmp_path / "x.toml")


def test_reference_frame_that_cannot_fold_is_refused_with_a_prefix(rig_dir):
    doc = json.loads((rig_dir / "robots" / "cobotta.json").read_text())
    doc["reference_frame"] = pose_from_xyz_rpy([0.01, 0, 0, 0, 0, 0]).tolist()
    (rig_dir / "robots" / "shifted.json").write_text(json.dumps(doc))
    _edit(rig_dir / "paper.toml", ('robot = "robots/cobotta.json"', 'robot = "robots/shifted.json"'))
    with pytest.raises(RigFileError, match=r"branches\.drill\.robot: .*shifted\.json: key 'reference_frame' must"):
        load_rig(rig_dir / "paper.toml")
