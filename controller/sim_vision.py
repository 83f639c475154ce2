"""Rendered camera + U-Net tracker for the live simulator, in a child process.

``fovcam controller --sim --camera render`` (and ``fovcam up --camera render``): at 32 Hz of sim
time the true camera view is rendered (:mod:`controller.tracker.render`, at ``scale`` of
1920×1080 with the same field of view), the shipped U-Net finds the tip, and the frame goes to the
console as JPEG. The child process has its own interpreter, so rendering and inference never take
the control loop's GIL; frames are dropped, never queued, when it falls behind.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import threading
import time

import numpy as np

from controller.hardware.interface import Frame
from controller.measurement import TipSample

__all__ = ["VisionProcess"]


def _worker(req, res, scale: float, seed: int, use_tracker: bool) -> None:  # pragma: no cover - child process
    import cv2

    from controller.camera import DEFAULT_INTRINSICS as K0, Intrinsics
    from controller.tracker.render import Style, TextureBank, render_scene

    K = Intrinsics(width=int(K0.width * scale), height=int(K0.height * scale), fx=K0.fx * scale, fy=K0.fy * scale,
                   cx=K0.cx * scale, cy=K0.cy * scale, fov_width=int(K0.fov_width * scale),
                   fov_height=int(K0.fov_height * scale))
    bank = TextureBank.get(seed + 7919, 4)
    rng = np.random.default_rng(seed)
    style = Style.random(rng, 4)
    net = None
    if use_tracker:
        from controller.tracker import load_tracker

        net = load_tracker(threads=1)
    while True:
        item = req.get()
        if item is None:
            return
        seq, t, x_cam, x_tip = item
        img, _ = render_scene(x_cam, x_tip, style, bank, K=K, rng=rng)
        tip = None
        if net is not None:
            r = net.predict(img)  # the network sees 576×576 either way; pixels come back at full res
            tip = (float(r.u), float(r.v), float(r.confidence), bool(r.visible))
        ok, jpeg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
        try:
            res.put_nowait((seq, t, time.time(), K.width, K.height, jpeg.tobytes() if ok else b"", tip))
        except queue.Full:
            pass


class VisionProcess:
    """Camera source (``latest() -> Frame``) and tracker source (``latest() -> (tip, frame_t)``).

    Args:
        driver: the :class:`controller.system.SimDriver` (true poses are read from its simulator).
        platform, a_true: the true model (to compute the true camera and tip poses).
        rate_hz: frames per second of sim time; scale: render resolution relative to 1920×1080.
        tracker: run the U-Net on each frame (False: camera feed only).
    """

    def __init__(self, driver, platform, a_true, rate_hz: float = 32.0, scale: float = 0.5, seed: int = 0,
                 tracker: bool = True):
        self.driver, self.platform, self.a_true = driver, platform, np.asarray(a_true, float)
        self.period = 1.0 / rate_hz
        ctx = mp.get_context("spawn")
        self._req, self._res = ctx.Queue(maxsize=1), ctx.Queue(maxsize=4)
        self._proc = ctx.Process(target=_worker, args=(self._req, self._res, scale, seed, tracker), daemon=True,
                                 name="fovcam-vision")
        self._proc.start()
        self._frame: Frame | None = None
        self._tip = (None, None)
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=f, daemon=True, name=n)
                         for f, n in ((self._feed, "vision-feed"), (self._receive, "vision-receive"))]
        for th in self._threads:
            th.start()

    def _feed(self) -> None:
        from controller.model import evaluate_model

        seq, next_t = 0, 0.0
        while not self._stop.is_set():
            sim = self.driver.sim
            with self.driver._lock:
                t, q = sim.t, sim.q.copy()
            if t >= next_t:
                next_t = t + self.period
                m = evaluate_model(self.platform, q, self.a_true)
                try:
                    self._req.put_nowait((seq, t, m.pose(1), m.pose(0)))
                    seq += 1
                except queue.Full:
                    pass  # the renderer is busy: drop this frame
            time.sleep(0.002)

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                seq, t, t_wall, w, h, jpeg, tip = self._res.get(timeout=0.2)
            except queue.Empty:
                continue
            self._frame = Frame(seq, t, t_wall, w, h, jpeg)
            if tip is not None:
                self._tip = (TipSample(*tip), t)

    # camera source
    def latest(self) -> Frame | None:
        return self._frame

    def tracker(self):
        """A tracker source object for the loop: ``latest() -> (tip | None, frame_t | None)``."""
        outer = self

        class _Source:
            def latest(self):
                return outer._tip

        return _Source()

    def close(self) -> None:
        self._stop.set()
        try:
            self._req.put_nowait(None)
        except queue.Full:
            pass
        self._proc.join(timeout=2)
        if self._proc.is_alive():
            self._proc.terminate()
