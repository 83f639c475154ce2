"""The live sim's vision process: rendered frames reach the camera source, the U-Net's tip the tracker."""

import time

import numpy as np
import pytest

from controller.kinematics import camera
from controller.kinematics.model import evaluate_model
from controller.sim.vision import VisionProcess
from controller.sim.world import SimDriver, SimWorld


@pytest.mark.slow
def test_rendered_frames_and_unet_tips_arrive():
    w = SimWorld(seed=1)
    drv = SimDriver(w, 0.004, realtime=True)
    vision = VisionProcess(drv, w.platform, w.a_true, tracker=True)
    src = vision.tracker()
    try:
        deadline = time.monotonic() + 90
        frames = set()
        tip, frame_t = None, None
        while time.monotonic() < deadline and (len(frames) < 5 or tip is None):
            drv.read()
            f = vision.latest()
            if f is not None:
                frames.add(f.seq)
                assert f.jpeg[:2] == b"\xff\xd8" and f.width == 960 and f.height == 540
            tip, frame_t = src.latest()
            time.sleep(0.01)
        assert len(frames) >= 5 and tip is not None
        m = evaluate_model(w.platform, drv.sim.q, w.a_true)  # robots at rest: the view does not change
        u, v = camera.project(m.pose(1), m.translation(0))
        assert tip.visible and np.hypot(tip.u - u, tip.v - v) < 30.0  # full-resolution pixels
    finally:
        vision.close()


@pytest.mark.slow
def test_replay_source_stamps_frames_in_sim_time_and_runs_at_32_hz():
    w = SimWorld(seed=1)
    drv = SimDriver(w, 0.004, realtime=True)
    vision = VisionProcess(drv, w.platform, w.a_true, tracker=True, source="replay", replay_frames=4)
    src = vision.tracker()
    try:
        assert vision.wait_ready(120)
        n0, t_start = vision.frames, time.monotonic()
        stamps = []
        while time.monotonic() - t_start < 2.0:
            drv.read()  # the sim advances in real time
            tip, frame_t = src.latest()
            if frame_t is not None and (not stamps or frame_t != stamps[-1]):
                stamps.append(frame_t)
                # a recent frame, on the driver's clock (the first may be one asked for before the loop)
                assert len(stamps) == 1 or abs(frame_t - drv.sim.t) < 0.1, (len(stamps), frame_t, drv.sim.t)
            time.sleep(0.004)
        rate = (vision.frames - n0) / (time.monotonic() - t_start)
        # 32 Hz where the network keeps up; on a slower machine, the network's own rate measured
        # here (the reference: one full-resolution frame in, one pixel out, same machine, same run)
        assert 25.0 <= rate <= 34.0 or rate >= 0.7 * _network_fps(w), rate
        assert np.all(np.diff(stamps) > 0)
        f = vision.latest()
        assert f.jpeg[:2] == b"\xff\xd8" and (f.width, f.height) == (960, 540)  # the console's copy
        m = evaluate_model(w.platform, drv.sim.q, w.a_true)
        u, v = camera.project(m.pose(1), m.translation(0))
        assert tip.visible and np.hypot(tip.u - u, tip.v - v) < 30.0
    finally:
        vision.close()


def _network_fps(w: SimWorld, n: int = 8) -> float:
    """Frames per second of the shipped U-Net on full-resolution frames of ``w``'s start scene."""
    from controller.tracker import load_tracker, render_frame

    m = evaluate_model(w.platform, w.q0, w.a_true)
    frame, _ = render_frame(m.pose(1), m.pose(0), rng=np.random.default_rng(0))
    net = load_tracker()
    net.predict(frame)
    t0 = time.perf_counter()
    for _ in range(n):
        net.predict(frame)
    return n / (time.perf_counter() - t0)


def test_vision_process_rejects_bad_options():
    w = SimWorld(seed=1)
    drv = SimDriver(w, 0.004)
    with pytest.raises(ValueError, match="source"):
        VisionProcess(drv, w.platform, w.a_true, source="webcam")
    with pytest.raises(ValueError, match="nice"):
        VisionProcess(drv, w.platform, w.a_true, nice="low")
