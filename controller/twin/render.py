r"""The twin's microscope camera: what the true camera sees, rendered in a child process, as JPEG bytes.

The child renders the scene (:func:`controller.tracker.render.render_scene`, the renderer of the
simulator and the tracker's training) at ``scale`` of the rig's resolution with the same field of view,
scales it up to the full resolution (``cv2.INTER_LINEAR``) and JPEG-encodes it once (the renderer's own
JPEG round trip is switched off: this encoding is the real one). At scale ½ that is about half the cost
of a full-resolution render (``python -m bench twin`` measures both). Requests are dropped, never
queued, while the child is busy; frames keep the stamp of the poses they show.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import threading
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from controller.kinematics.camera import FOCUS_DISTANCE_M, Intrinsics

__all__ = ["TwinCamera", "render_jpeg"]


def render_jpeg(x_cam, x_tip, style, bank, K: Intrinsics, scale: float, rng, quality: int = 85) -> bytes:
    """One frame as JPEG bytes at ``K``'s full size, rendered at ``scale`` (≤ 1) of it; ``style`` with
    ``jpeg_quality = None`` (no second JPEG pass)."""
    import cv2

    from controller.sim.camera import scaled_intrinsics
    from controller.tracker.render import render_scene

    Ks = K if scale == 1.0 else scaled_intrinsics(K, scale)
    img = render_scene(x_cam, x_tip, style, bank, K=Ks, rng=rng)[0]
    if img.shape[1] != K.width or img.shape[0] != K.height:
        img = cv2.resize(img, (K.width, K.height), interpolation=cv2.INTER_LINEAR)
    ok, jpeg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    return jpeg.tobytes() if ok else b""


def _worker(req, res, opts: dict) -> None:  # pragma: no cover - child process
    from controller.tracker.parent_watch import exit_with_parent
    from controller.tracker.process import lower_priority
    from controller.tracker.render import Style, TextureBank

    exit_with_parent()  # a parent killed outright must not leave this child running
    lower_priority(opts["nice"])
    seed = opts["seed"]
    bank, rng = TextureBank.get(seed + 7919, 4), np.random.default_rng(seed)
    style = replace(Style.random(rng, 4), jpeg_quality=None, focus_m=opts["focus_m"])  # one specimen and lighting
    # per session, sharp at the camera's focus distance
    res.put(("ready", None))
    while True:
        item = req.get()
        if item is None:
            return
        stamp, x_cam, x_tip = item
        res.put((stamp, render_jpeg(x_cam, x_tip, style, bank, opts["K"], opts["scale"], rng, opts["quality"])))


class TwinCamera:
    """Render requests in, JPEG frames out (``on_frame(stamp, jpeg)`` on a receiver thread).

    Args:
        K: the rig's intrinsics (full resolution). scale: render scale in (0, 1].
        seed: specimen, lighting and noise. quality: JPEG quality. nice: the child's CPU priority
            (``"idle"``: SCHED_IDLE, like the controller's vision child; or a niceness).
        focus_m: the camera's focus distance [m], where the frames are sharp (the rig's ``focus_distance_m``).
    """

    def __init__(self, K: Intrinsics, on_frame: Callable[[float, bytes], None], scale: float = 0.5, seed: int = 0,
                 quality: int = 85, nice: int | str = "idle", focus_m: float = FOCUS_DISTANCE_M) -> None:
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"render scale must be in (0, 1], got {scale!r}")
        ctx = mp.get_context("spawn")
        self._req, self._res = ctx.Queue(maxsize=1), ctx.Queue(maxsize=2)
        opts = {"K": K, "scale": float(scale), "seed": int(seed), "quality": int(quality), "nice": nice,
                "focus_m": float(focus_m)}
        self._proc = ctx.Process(target=_worker, args=(self._req, self._res, opts), daemon=True, name="fovcam-twin-camera")
        self._proc.start()
        self.on_frame = on_frame
        self.ready = threading.Event()
        self.frames = self.dropped = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, daemon=True, name="twin-camera")
        self._thread.start()

    def submit(self, stamp: float, x_cam: np.ndarray, x_tip: np.ndarray) -> bool:
        """Ask for the frame of poses ``x_cam``, ``x_tip`` (unit dual quaternions) at ``stamp`` [s];
        False when the renderer is busy (the frame is dropped)."""
        try:
            self._req.put_nowait((stamp, np.asarray(x_cam, float), np.asarray(x_tip, float)))
            return True
        except queue.Full:
            self.dropped += 1
            return False

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                stamp, jpeg = self._res.get(timeout=0.2)
            except queue.Empty:
                continue
            except (EOFError, OSError, ValueError):
                return
            if stamp == "ready":
                self.ready.set()
                continue
            self.frames += 1
            self.on_frame(stamp, jpeg)

    def alive(self) -> bool:
        return self._proc.is_alive()

    def close(self) -> None:
        from controller.tracker.process import stop_child

        self._stop.set()
        stop_child(self._req, self._proc)
