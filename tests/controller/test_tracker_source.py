"""Replayed camera frames and the loop's view of a tracker thread."""

import os
import threading
import time

import numpy as np
import pytest

from controller.control.measurement import TipSample
from controller.hardware.camera import ReplayCamera
from controller.tracker.source import start_tracker


def _images(n):
    return [np.full((4, 4, 3), i, np.uint8) for i in range(n)]


def test_replay_camera_paces_frames_cycles_and_stamps_with_the_clock():
    clock = {"t": 12.5}
    cam = ReplayCamera(_images(3), rate_hz=50.0, clock=lambda: clock["t"], truths=[(1.0, 2.0), None, (3.0, 4.0)])
    t0 = time.monotonic()
    frames = [cam.read(timeout=1.0) for _ in range(7)]
    elapsed = time.monotonic() - t0
    assert [int(f.image[0, 0, 0]) for f in frames] == [0, 1, 2, 0, 1, 2, 0]
    assert [f.index for f in frames] == list(range(7))
    assert all(f.timestamp == 12.5 for f in frames) and frames[0].truth == (1.0, 2.0) and frames[1].truth is None
    assert 6 / 50.0 - 0.01 <= elapsed < 0.5  # paced at 50 Hz
    cam.close()
    assert cam.read(timeout=0.1) is None


def test_replay_camera_times_out_and_rejects_bad_input():
    cam = ReplayCamera(_images(1), rate_hz=1.0)
    assert cam.read(timeout=0.5) is not None
    t0 = time.monotonic()
    assert cam.read(timeout=0.05) is None  # next frame is due in 1 s
    assert time.monotonic() - t0 < 0.5
    with pytest.raises(ValueError, match="images"):
        ReplayCamera([])
    with pytest.raises(ValueError, match="rate_hz"):
        ReplayCamera(_images(1), rate_hz=0)


def test_threaded_tracker_gives_latest_tip_with_its_frame_time_at_lower_priority():
    niceness = []

    def predict(img):
        niceness.append(os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))
        return TipSample(float(img[0, 0, 0]), -2.0, 0.9, True)

    clock = {"t": 0.0}
    tr = start_tracker(ReplayCamera(_images(2), rate_hz=100.0, clock=lambda: clock["t"]), predict, nice=7)
    try:
        deadline = time.monotonic() + 5.0
        while tr.latest() == (None, None) and time.monotonic() < deadline:
            time.sleep(0.005)
        clock["t"] = 3.25
        deadline = time.monotonic() + 5.0
        while tr.latest()[1] != 3.25 and time.monotonic() < deadline:
            time.sleep(0.005)
        tip, frame_t = tr.latest()
        assert isinstance(tip, TipSample) and frame_t == 3.25
        assert tip.v == -2.0 and tip.confidence == pytest.approx(0.9) and tip.visible
        assert tr.frames >= 2
        assert niceness and all(n >= 7 for n in niceness)
    finally:
        tr.close()
