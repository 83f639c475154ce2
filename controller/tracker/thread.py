r"""Background tracking: :class:`TrackerThread` reads a :class:`CameraSource` and runs the tracker.

The caller never waits for inference: :meth:`TrackerThread.latest` returns immediately with the
most recent :class:`TrackedTip` (result + the frame's timestamp [s] and index), or None before
the first frame is processed. Frames that arrive while inference runs are not queued: the source
is read again only after each inference, so results always refer to a recent frame.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from controller.hardware.camera import CameraSource


@dataclass(frozen=True)
class TrackedTip:
    """A tracker result tied to its frame: ``timestamp`` [s] of the frame, ``latency`` [s] wall time."""

    result: object  # TipSample
    timestamp: float
    index: int
    latency: float
    truth: tuple[float, float] | None = None


class TrackerThread:
    """Daemon thread: ``source.read()`` → ``predict(frame.image)`` → publish.

    Args:
        source: any :class:`CameraSource`.
        predict: ``image -> TipSample`` (e.g. ``TipTracker.predict``).
        on_result: optional callback called from the worker thread with each :class:`TrackedTip`.
    """

    def __init__(self, source: CameraSource, predict: Callable, on_result: Callable | None = None) -> None:
        self.source, self.predict, self.on_result = source, predict, on_result
        self._lock = threading.Lock()
        self._latest: TrackedTip | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tracker", daemon=True)
        self.frames = 0
        self.error: BaseException | None = None

    def start(self) -> TrackerThread:
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                frame = self.source.read(timeout=0.1)
                if frame is None:
                    continue
                t0 = time.monotonic()
                res = self.predict(frame.image)
                out = TrackedTip(res, frame.timestamp, frame.index, time.monotonic() - t0, frame.truth)
                with self._lock:
                    self._latest = out
                    self.frames += 1
                if self.on_result is not None:
                    self.on_result(out)
        except BaseException as exc:  # keep the error for the owner; never kill the caller
            self.error = exc

    def latest(self) -> TrackedTip | None:
        """Most recent result (non-blocking)."""
        with self._lock:
            return self._latest

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        self.source.close()
        self._thread.join(timeout)

    def __enter__(self) -> TrackerThread:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
