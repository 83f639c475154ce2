"""The live sim's vision process: rendered frames reach the camera source, the U-Net's tip the tracker."""

import time

import numpy as np
import pytest

from controller import camera
from controller.model import evaluate_model
from controller.sim_vision import VisionProcess
from controller.system import SimDriver, SimWorld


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
