"""The loop's tracker interface over a :class:`~controller.tracker.thread.TrackerThread`.

The control loop asks ``tracker.latest() -> (TipSample | None, frame_t | None)`` every tick and
never waits; :class:`ThreadedTracker` answers from the thread's most recent result, so camera
reads and U-Net inference (which release the GIL in OpenCV and torch) run beside the loop.
"""

from __future__ import annotations

import os
import threading

__all__ = ["ThreadedTracker", "start_tracker"]


def _at_nice(predict, nice: int):
    """``predict`` that first lowers its calling thread's CPU priority to ``nice`` (Linux: per thread)."""
    state = {"set": False}

    def run(image):
        if not state["set"]:
            state["set"] = True
            try:
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
            except (OSError, AttributeError):
                pass
        return predict(image)

    return run


def start_tracker(source, predict, nice: int = 0) -> ThreadedTracker:
    """Start a TrackerThread on ``source`` (a CameraSource) with ``predict`` (e.g. TipTracker.predict)
    and return the loop's view of it.

    ``nice`` > 0 lowers the thread's CPU priority. The default keeps it at the process's: the
    thread holds the GIL between torch calls, and a niced GIL holder preempted by another process
    makes the (real-time) loop thread wait for it; measured with a training job on the other core,
    40 s: 123 overruns at nice 0 vs 177 at nice 10 (``bench/loop_bench.py``, ``TRACKER_NICE``).
    """
    from controller.tracker.thread import TrackerThread

    return ThreadedTracker(TrackerThread(source, _at_nice(predict, nice)).start())


class ThreadedTracker:
    """Adapter: ``latest()`` → (TipSample, frame timestamp [s]) of the newest tracked frame.

    Args:
        thread: a started (or to be started) :class:`~controller.tracker.thread.TrackerThread`.
    """

    def __init__(self, thread) -> None:
        self.thread = thread

    def latest(self):
        tip = self.thread.latest()
        if tip is None:
            return None, None
        return tip.result, tip.timestamp

    @property
    def frames(self) -> int:
        return self.thread.frames

    def close(self) -> None:
        self.thread.stop()
