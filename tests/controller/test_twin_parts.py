"""The twin's parts (robots driven by CDR bytes, truth, camera frames) and the hardware mode's ROS 2 camera
(subscriber, start-up check, vision child process), without the processes of test_hil.py."""

from __future__ import annotations

import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from controller.hardware.cdr import CompressedImageMsg, Float64MultiArrayMsg, ImageMsg, JointStateMsg
from controller.hardware.ros2_camera import EncodedFrame, Ros2Camera, image_kind
from controller.hardware.startup import StartupError, check_first_image
from controller.kinematics import camera
from controller.kinematics.model import evaluate_model
from controller.sim.world import SimWorld
from controller.tracker.process import TrackerProcess, decode_image
from controller.twin.robot import TwinRobot
from controller.twin.truth import truth
from tests.controller.zenoh_util import endpoint, zenoh_pair  # noqa: F401 (fixtures)
from tests.deploy.procs import REPO

JOINTS = [[f"r1_joint{i}" for i in range(1, 9)], [f"r2_joint{i}" for i in range(1, 9)]]


@pytest.fixture(scope="module")
def world():
    return SimWorld(0, "typical")


def test_twin_robot_obeys_cdr_commands_holds_them_and_times_out(world):
    r = TwinRobot(world.platform, world.a_true, world.q0, JOINTS, command_timeout_s=0.1)
    v = np.zeros(8)
    v[0] = 0.05  # stage [rad/s]
    assert r.on_command(0, Float64MultiArrayMsg(v).encode(), now=10.0)
    r.step(10.0)
    r.step(10.01)
    r.step(10.02)
    assert r.q()[0] == pytest.approx(world.q0[0] + 0.05 * 0.02, abs=1e-12)  # 20 ms at 0.05 rad/s
    r.step(10.09)  # a 70 ms stall integrates at most 20 ms
    assert r.q()[0] == pytest.approx(world.q0[0] + 0.05 * 0.04, abs=1e-12)
    r.step(10.2)  # the command is 0.2 s old: zero from here
    r.step(10.3)
    assert r.q()[0] == pytest.approx(world.q0[0] + 0.05 * 0.04, abs=1e-12)
    q = r.q()
    for bad in (Float64MultiArrayMsg(np.ones(7)).encode(), Float64MultiArrayMsg(np.full(8, np.nan)).encode(), b"junk"):
        assert not r.on_command(1, bad, now=10.3)
    assert r.bad_commands == 3 and r.commands == 1
    r.step(10.31)
    assert np.array_equal(r.q(), q)
    msgs = [JointStateMsg.decode(b) for b in r.joint_states(1234.5)]
    assert [m.name for m in msgs] == JOINTS and msgs[0].stamp == pytest.approx(1234.5)
    assert np.array_equal(np.concatenate([m.position for m in msgs]), q)


def test_truth_is_the_true_tip_against_the_true_camera(world):
    m = evaluate_model(world.platform, world.q0, world.a_true)
    d = truth(5.0, m, camera.DEFAULT_INTRINSICS, (camera.FOCUS_DISTANCE_M, camera.FOCUS_BAND_M))
    uv = camera.project(m.pose(1), m.translation(0))
    assert d["t"] == 5.0 and d["in_real_fov"] is True and d["in_focus"] is True
    assert (d["u"], d["v"]) == pytest.approx(uv, abs=1e-9)
    assert d["theta_deg"] == pytest.approx(np.degrees(camera.angle_to_axis(m.pose(1), m.translation(0))), abs=1e-9)
    assert d["focus_m"] == pytest.approx(np.linalg.norm(m.translation(0) - m.translation(1)), abs=1e-12)
    q = world.q0.copy()
    q[2] += 0.2  # R1's first COBOTTA joint turns away: the true tip leaves the view
    far = truth(5.0, evaluate_model(world.platform, q, world.a_true), camera.DEFAULT_INTRINSICS, (0.405, 0.005))
    assert far["in_real_fov"] is False and far["theta_deg"] > 0.55


def _publish(session, key, payload, n=5):
    pub = session.declare_publisher(key)
    for _ in range(n):
        pub.put(payload)
        time.sleep(0.05)
    pub.undeclare()


def test_ros2_camera_keeps_the_newest_frame_and_counts_bad_ones(zenoh_pair):
    a, b = zenoh_pair
    cam = Ros2Camera(a, "camera/image_raw/compressed")
    time.sleep(0.3)
    img = np.full((54, 96, 3), 128, np.uint8)
    jpeg = cv2.imencode(".jpg", img)[1].tobytes()
    _publish(b, "camera/image_raw/compressed", CompressedImageMsg(7.25, "cam", "rgb8; jpeg compressed bgr8", jpeg).encode())
    _publish(b, "camera/image_raw/compressed", CompressedImageMsg(7.5, "cam", "tiff", jpeg).encode(), 1)
    _publish(b, "camera/image_raw/compressed", b"\x00\x01\x00\x00\x05", 1)
    f = cam.wait_next(0, 2.0)
    assert f is not None and f.kind == "jpeg" and f.stamp == pytest.approx(7.25) and f.data == jpeg
    assert cam.received >= 2 and cam.decode_errors == 2
    assert cam.wait_next(cam.received, 0.1) is None  # nothing newer
    raw = Ros2Camera(a, "camera/image_raw", compressed=False)
    time.sleep(0.3)
    _publish(b, "camera/image_raw", ImageMsg(1.0, "cam", 54, 96, "rgb8", 0, 96 * 3, img.tobytes()).encode(), 2)
    g = raw.wait_next(0, 2.0)
    assert (g.kind, g.width, g.height) == ("rgb8", 96, 54)
    assert np.array_equal(decode_image(g.kind, g.data, g.width, g.height), img)
    cam.close()
    raw.close()
    assert image_kind("png") == "png" and image_kind("bgr8; jpeg compressed bgr8") == "jpeg" and image_kind("x") is None


class _OneFrame:
    key = "camera/image_raw/compressed"

    def __init__(self, frame):
        self.frame, self.closed = frame, False

    def wait_next(self, after, timeout=None):
        if self.frame is not None and self.frame.seq > after:
            return self.frame
        time.sleep(min(timeout or 0.05, 0.05))
        return None

    def close(self):
        self.closed = True


def test_first_image_check_names_sizes_and_the_file():
    jpeg = cv2.imencode(".jpg", np.zeros((540, 960, 3), np.uint8))[1].tobytes()
    check_first_image(_OneFrame(EncodedFrame(1, 0.0, "jpeg", jpeg)), (960, 540), "cam.yaml")
    with pytest.raises(StartupError) as e:
        check_first_image(_OneFrame(EncodedFrame(1, 0.0, "jpeg", jpeg)), (1920, 1080), "cam.yaml")
    assert str(e.value) == ("camera/image_raw/compressed: the camera sends 960x540 images, the intrinsics file "
                            "cam.yaml is for 1920x1080")
    with pytest.raises(StartupError, match="does not decode"):
        check_first_image(_OneFrame(EncodedFrame(1, 0.0, "jpeg", b"not a jpeg")), (960, 540), "cam.yaml")
    with pytest.raises(StartupError, match=r"no image on camera/image_raw/compressed within 0.2 s"):
        check_first_image(_OneFrame(None), (960, 540), "cam.yaml", timeout_s=0.2)


@pytest.mark.slow
def test_tracker_process_finds_the_tip_in_a_rendered_full_resolution_jpeg(world):
    from controller.tracker.render import Style, TextureBank
    from controller.twin.render import render_jpeg

    m = evaluate_model(world.platform, world.q0, world.a_true)
    style = Style.random(np.random.default_rng(3), 4)
    style.jpeg_quality = None
    jpeg = render_jpeg(m.pose(1), m.pose(0), style, TextureBank.get(7919, 4), camera.DEFAULT_INTRINSICS, 0.5,
                       np.random.default_rng(3))
    assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR).shape == (1080, 1920, 3)
    small = cv2.imencode(".jpg", np.zeros((100, 200, 3), np.uint8))[1].tobytes()

    class Feed:  # a camera at 20 Hz: one frame of the wrong size, then the rendered one again and again
        key = "k"

        def wait_next(self, after, timeout=None):
            time.sleep(0.05)
            return EncodedFrame(after + 1, 3.0, "jpeg", small) if after == 0 else EncodedFrame(after + 1, 4.0, "jpeg", jpeg)

        def close(self):
            pass

    vision = TrackerProcess(Feed(), camera.DEFAULT_INTRINSICS, nice=0)
    try:
        assert vision.wait_ready(120)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and vision.tracker().latest()[0] is None:
            time.sleep(0.05)
        tip, t = vision.tracker().latest()
        u, v = camera.project(m.pose(1), m.translation(0))
        assert t == 4.0 and tip.visible and np.hypot(tip.u - u, tip.v - v) < 20.0, (tip, u, v)
        f = vision.latest()
        assert f.jpeg[:2] == b"\xff\xd8" and (f.width, f.height) == (960, 540) and f.t_sim == 4.0
        assert vision.results.bad == 1  # the 200x100 frame: refused, counted
    finally:
        vision.close()


def _twin(*args):
    return subprocess.run([sys.executable, "-m", "controller.cli", "twin", *args], capture_output=True, text=True,
                          timeout=60, cwd=REPO)


def test_twin_refuses_bad_input_with_one_line(tmp_path):
    sim_rig = REPO / "rigs" / "ur5e_pair.toml"  # driver and camera of kind sim: nothing to play
    r = _twin("--rig", str(sim_rig))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith(f"fovcam twin: {sim_rig}: driver.kind: = 'sim': fovcam twin plays ROS 2 robots")
    r = _twin("--rig", str(REPO / "rigs" / "paper.toml"), "--render-scale", "0")
    assert r.returncode == 2 and r.stderr == "fovcam twin: --render-scale = 0: must lie in (0, 1]\n"
    r = _twin("--rig", str(tmp_path / "none.toml"))
    assert r.returncode == 2 and r.stderr == f"fovcam twin: {tmp_path / 'none.toml'}: no such file\n"


@pytest.mark.slow
def test_opencv_capture_of_a_video_file_is_tracked_and_its_size_checked(world, tmp_path):
    from controller.hardware.startup import check_capture_size
    from controller.tracker.render import Style, TextureBank
    from controller.twin.render import render_jpeg

    m = evaluate_model(world.platform, world.q0, world.a_true)
    style = Style.random(np.random.default_rng(4), 4)
    style.jpeg_quality = None
    img = cv2.imdecode(np.frombuffer(render_jpeg(m.pose(1), m.pose(0), style, TextureBank.get(7919, 4),
                                                 camera.DEFAULT_INTRINSICS, 0.5, np.random.default_rng(4)),
                                     np.uint8), cv2.IMREAD_COLOR)
    clips = {}
    for name, frame in (("full.avi", img), ("half.avi", cv2.resize(img, (960, 540)))):
        w = cv2.VideoWriter(str(tmp_path / name), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, frame.shape[1::-1])
        for _ in range(4):
            w.write(frame)
        w.release()
        clips[name] = str(tmp_path / name)
    vision = TrackerProcess(None, camera.DEFAULT_INTRINSICS, nice=0, capture=(clips["full.avi"], "any"))
    try:
        assert vision.wait_ready(120) and vision.kind == "opencv"
        check_capture_size(vision, clips["full.avi"], (1920, 1080), "cam.yaml")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and vision.tracker().latest()[0] is None:
            time.sleep(0.05)
        tip, t = vision.tracker().latest()
        u, v = camera.project(m.pose(1), m.translation(0))
        assert tip.visible and np.hypot(tip.u - u, tip.v - v) < 20.0 and abs(t - time.time()) < 5.0, (tip, t)
        n = vision.frames
        time.sleep(1.0)
        assert vision.frames > n  # the 4-frame clip loops at its 20 fps
    finally:
        vision.close()
    vision = TrackerProcess(None, camera.DEFAULT_INTRINSICS, tracker=False, nice=0, capture=(clips["half.avi"], "any"))
    try:
        assert vision.wait_ready(60)
        with pytest.raises(StartupError) as e:
            check_capture_size(vision, clips["half.avi"], (1920, 1080), "cam.yaml")
        assert str(e.value) == (f"capture {clips['half.avi']!r}: the camera sends 960x540 images, the intrinsics "
                                "file cam.yaml is for 1920x1080")
    finally:
        vision.close()
    vision = TrackerProcess(None, camera.DEFAULT_INTRINSICS, tracker=False, nice=0,
                            capture=(str(tmp_path / "missing.avi"), "any"))
    try:
        assert not vision.wait_ready(30)
        time.sleep(0.3)
        assert vision.results.failure == f"cannot open the capture {str(tmp_path / 'missing.avi')!r} (api any)"
    finally:
        vision.close()


def test_the_robot_role_may_put_the_rig_camera_key():
    from controller.bus.rights import ROLE_RIGHTS, peer_access_control
    from controller.cli.hardware import robot_keys
    from controller.rig import load_rig

    keys = robot_keys(load_rig(REPO / "rigs" / "paper.toml"))
    assert keys == (("r1/joint_states", "r2/joint_states", "camera/image_raw/compressed"),
                    ("r1/forward_velocity_controller/commands", "r2/forward_velocity_controller/commands"))
    assert ROLE_RIGHTS["robot"].states == keys[0]  # the conventions are the paper rig's keys
    acl = peer_access_control("sim", keys)
    robot_in = [r for r in acl["rules"] if r["id"] == "robot-states-in"]
    assert robot_in and "camera/image_raw/compressed" in robot_in[0]["key_exprs"], acl["rules"]
