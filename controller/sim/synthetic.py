"""Stand-in camera and tracker for running the controller process without the renderer / U-Net.

:class:`SyntheticCamera` encodes a small moving test pattern to JPEG with OpenCV on its own thread
at ``rate_hz`` (default 32 Hz, the paper's image pipeline rate).
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from controller.hardware.interface import JpegFrame

log = logging.getLogger(__name__)


class NullTracker:
    """A tracker that never measures (adaptation stays paused)."""

    def latest(self):
        return None, None


class FixedTracker:
    """Returns ``result`` stamped with ``frame_t`` (tests set both)."""

    def __init__(self, result=None, frame_t: float | None = None):
        self.result, self.frame_t = result, frame_t

    def latest(self):
        return self.result, self.frame_t


class SyntheticCamera:
    def __init__(self, rate_hz: float = 32.0, width: int = 640, height: int = 360, quality: int = 80):
        self.period = 1.0 / rate_hz
        self.width, self.height, self.quality = width, height, quality
        self._frame: JpegFrame | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="synthetic-camera", daemon=True)
        self._t0 = time.perf_counter()
        self._thread.start()

    def _render(self, seq: int) -> bytes:
        import cv2

        img = np.zeros((self.height, self.width, 3), np.uint8)
        img[:] = (40, 40, 40)
        x = int((0.5 + 0.4 * np.cos(seq * 0.05)) * self.width)
        y = int((0.5 + 0.4 * np.sin(seq * 0.05)) * self.height)
        cv2.circle(img, (x, y), 12, (0, 200, 255), -1)
        cv2.putText(img, f"synthetic {seq}", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2)
        ok, buf = cv2.imencode(".jpg", img, [int(cv2.IMWRITE_JPEG_QUALITY), self.quality])
        if not ok:
            raise RuntimeError("cv2.imencode failed")
        return buf.tobytes()

    def _run(self) -> None:
        seq = 0
        next_t = time.perf_counter()
        while not self._stop.is_set():
            try:
                jpeg = self._render(seq)
                now = time.perf_counter()
                self._frame = JpegFrame(seq, now - self._t0, time.time(), self.width, self.height, jpeg)
                seq += 1
            except Exception:
                log.exception("synthetic camera frame failed")
            next_t += self.period
            delay = next_t - time.perf_counter()
            if delay < -self.period:  # fell behind: resynchronise instead of bursting
                next_t = time.perf_counter()
            self._stop.wait(max(0.0, delay))

    def latest(self) -> JpegFrame | None:
        return self._frame

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
