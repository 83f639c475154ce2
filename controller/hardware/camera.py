r"""Camera sources: a :class:`CameraSource` protocol, a and :class:`OpenCVCamera` / :class:`ReplayCamera` (the rendering ``SimCamera`` is in :mod:`controller.sim.camera`).

A source hands out :class:`Frame` objects (BGR uint8 image, timestamp [s], running index).
``read()`` blocks until the next frame is due/available (at most ``timeout`` s) and returns None
when none arrived in time or the source is closed/exhausted.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Frame:
    """One camera frame. ``timestamp``: sim time or monotonic wall time [s]; ``truth``: true tip (u, v) if known."""

    image: np.ndarray
    timestamp: float
    index: int
    truth: tuple[float, float] | None = None


@runtime_checkable
class CameraSource(Protocol):
    def read(self, timeout: float | None = None) -> Frame | None: ...

    def close(self) -> None: ...


class OpenCVCamera:
    """``cv2.VideoCapture`` on a device index, URL or video file.

    Timestamps: the container's position (CAP_PROP_POS_MSEC / 1000) for files when
    ``file_time=True``, otherwise monotonic wall time at capture [s].
    """

    def __init__(self, source: int | str, file_time: bool | None = None, api: int | None = None) -> None:
        import cv2

        self._cv2 = cv2
        self.cap = cv2.VideoCapture(source) if api is None else cv2.VideoCapture(source, api)
        if not self.cap.isOpened():
            raise RuntimeError(f"cannot open video source {source!r}")
        self.file_time = isinstance(source, str) and "://" not in source if file_time is None else file_time
        self._i = 0
        self._lock = threading.Lock()

    def read(self, timeout: float | None = None) -> Frame | None:
        with self._lock:
            if self.cap is None:
                return None
            ok, img = self.cap.read()
            if not ok:
                return None
            ts = self.cap.get(self._cv2.CAP_PROP_POS_MSEC) / 1e3 if self.file_time else time.monotonic()
            self._i += 1
            return Frame(img, float(ts), self._i - 1)

    def close(self) -> None:
        with self._lock:
            if self.cap is not None:
                self.cap.release()
                self.cap = None


class ReplayCamera:
    """Replays recorded or pre-rendered frames in a loop at ``rate_hz`` of wall time, stamped by ``clock``.

    A stand-in for a capture card playing a fixed scene: benchmarks use it to run the tracker on
    rendered frames without paying the renderer (which, in the simulator, stands for the camera
    hardware) inside the measured process.

    Args:
        images: BGR uint8 frames; truths: optional true tip pixel per frame.
        clock: timestamp source [s] (e.g. the driver's sim time); default monotonic wall time.
    """

    def __init__(self, images, rate_hz: float = 32.0, clock: Callable[[], float] | None = None, truths=None) -> None:
        if len(images) == 0:
            raise ValueError("images must hold at least one frame")
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.images, self.truths = list(images), None if truths is None else list(truths)
        self.period, self.clock = 1.0 / rate_hz, clock or time.monotonic
        self._next = time.monotonic()
        self._i = 0
        self._closed = threading.Event()

    def read(self, timeout: float | None = None) -> Frame | None:
        wait = self._next - time.monotonic()
        if timeout is not None and wait > timeout:
            self._closed.wait(timeout)
            return None
        if wait > 0 and self._closed.wait(wait):
            return None
        if self._closed.is_set():
            return None
        self._next = max(self._next + self.period, time.monotonic() - self.period)  # drop, never queue
        k = self._i % len(self.images)
        self._i += 1
        truth = None if self.truths is None else self.truths[k]
        return Frame(self.images[k], float(self.clock()), self._i - 1, truth)

    def close(self) -> None:
        self._closed.set()
