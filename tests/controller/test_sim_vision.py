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
def test_replay_source_stamps_frames_in_sim_time():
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
                # on the driver's clock (sim time from 0, not the host's monotonic clock) and never ahead of it;
                # recent within 0.5 s, which the render, the network and the pipe stay under on a loaded
                # 2-core machine (the first frame may be one asked for before the loop)
                assert frame_t <= drv.sim.t + 1e-9, (frame_t, drv.sim.t)
                assert len(stamps) == 1 or drv.sim.t - frame_t < 0.5, (len(stamps), frame_t, drv.sim.t)
            time.sleep(0.004)
        # frames keep coming (their rate is the pipeline benchmark's figure, python -m bench pipeline)
        assert vision.frames - n0 >= 4 and len(stamps) >= 4, (vision.frames - n0, len(stamps))
        assert np.all(np.diff(stamps) > 0)
        f = vision.latest()
        assert f.jpeg[:2] == b"\xff\xd8" and (f.width, f.height) == (960, 540)  # the console's copy
        m = evaluate_model(w.platform, drv.sim.q, w.a_true)
        u, v = camera.project(m.pose(1), m.translation(0))
        assert tip.visible and np.hypot(tip.u - u, tip.v - v) < 30.0
    finally:
        vision.close()


def test_vision_process_rejects_bad_options():
    w = SimWorld(seed=1)
    drv = SimDriver(w, 0.004)
    with pytest.raises(ValueError, match="source"):
        VisionProcess(drv, w.platform, w.a_true, source="webcam")
    with pytest.raises(ValueError, match="nice"):
        VisionProcess(drv, w.platform, w.a_true, nice="low")
