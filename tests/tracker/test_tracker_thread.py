import threading
import time

import cv2
import numpy as np
import pytest

from controller.hardware.camera import CameraSource, Frame, OpenCVCamera
from controller.sim.camera import SimCamera
from controller.tracker.dataset import sample_poses
from controller.tracker.thread import TrackerThread


class ListSource:
    def __init__(self, n, period=0.01):
        self.n, self.i, self.period = n, 0, period
        self.closed = False

    def read(self, timeout=None):
        if self.closed or self.i >= self.n:
            time.sleep(0.01)
            return None
        time.sleep(self.period)
        self.i += 1
        return Frame(np.full((4, 4, 3), self.i, np.uint8), 100.0 + self.i / 32, self.i)

    def close(self):
        self.closed = True


def test_latest_never_blocks_and_carries_timestamps():
    src = ListSource(40)
    assert isinstance(src, CameraSource)
    busy = threading.Event()

    def slow_predict(img):
        busy.set()
        time.sleep(0.05)  # 50 ms "inference"
        return int(img[0, 0, 0])

    with TrackerThread(src, slow_predict) as trk:
        assert trk.latest() is None or trk.latest().index >= 1
        busy.wait(1.0)
        worst, seen = 0.0, []
        t_end = time.monotonic() + 0.6
        while time.monotonic() < t_end:
            t = time.perf_counter()
            r = trk.latest()
            worst = max(worst, time.perf_counter() - t)
            if r is not None:
                seen.append(r)
            time.sleep(0.002)
    assert worst < 0.005  # never waits for the 50 ms inference
    assert seen and all(r.result == r.index for r in seen)  # result belongs to that frame
    assert all(abs(r.timestamp - (100.0 + r.index / 32)) < 1e-12 for r in seen)
    idx = [r.index for r in seen]
    assert idx == sorted(idx) and idx[-1] > idx[0]
    assert 0.04 < seen[-1].latency < 0.2
    assert trk.error is None


def test_sim_camera_ticks_on_sim_time_and_drops_stale_frames():
    rng = np.random.default_rng(0)
    x_cam, x_tip = sample_poses(rng)
    now = [0.0]
    cam = SimCamera(lambda t: (x_cam, x_tip), clock=lambda: now[0], rate_hz=32.0, seed=3, n_textures=1)
    f0 = cam.read(timeout=0.05)
    assert f0.index == 0 and f0.timestamp == 0.0 and f0.image.shape == (1080, 1920, 3)
    assert f0.truth is not None
    assert cam.read(timeout=0.02) is None  # sim clock did not advance: no new frame
    now[0] = 1.0 / 32 + 1e-6
    assert cam.read(timeout=0.05).index == 1
    now[0] = 0.5  # jump: frames 2..15 are dropped, the latest due one is delivered
    f = cam.read(timeout=0.05)
    assert f.index == 16 and abs(f.timestamp - 0.5) < 1e-12
    cam.close()
    assert cam.read(timeout=0.05) is None


def test_opencv_camera_reads_a_video_file(tmp_path):
    path = str(tmp_path / "clip.avi")
    w = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 32.0, (160, 120))
    if not w.isOpened():
        pytest.skip("no MJPG writer in this OpenCV build")
    for i in range(5):
        w.write(np.full((120, 160, 3), 40 * i, np.uint8))
    w.release()
    cam = OpenCVCamera(path)
    frames = [cam.read() for _ in range(6)]
    cam.close()
    assert [f is None for f in frames] == [False] * 5 + [True]
    assert [f.index for f in frames[:5]] == list(range(5))
    assert abs(float(frames[3].image.mean()) - 120) < 6
    ts = [f.timestamp for f in frames[:5]]
    assert all(b > a for a, b in zip(ts, ts[1:], strict=False))
    with pytest.raises(RuntimeError):
        OpenCVCamera(str(tmp_path / "missing.avi"))
