r"""The controller's vision child process for a real camera, and what it shares with the simulator's.

:class:`TrackerProcess` (hardware mode: ``[camera.source] kind = "ros2"``) takes encoded frames from a
camera object with ``wait_next(seq, timeout) -> EncodedFrame | None``
(:class:`~controller.hardware.ros2_camera.Ros2Camera`) on a feeder thread and hands the newest to a
child process (its own interpreter, ``SCHED_IDLE``: never on the control loop's GIL or time slice),
which decodes it (a JPEG of 1600 px or wider at half size, ``cv2.IMREAD_REDUCED_COLOR_2``: the U-Net's
576-px input is smaller still), checks its size against the intrinsics, runs the U-Net tracker
(:class:`~controller.tracker.roi.RoiTracker`; tip pixels come back in full-resolution, centre-adjusted
coordinates of ``K``) and encodes the console's JPEG (``jpeg_width`` wide). Frames are dropped, never
queued, when the child is busy. Stamps stay the camera's (header time [s], the joint states' clock).

Shared with :mod:`controller.sim.vision`: :func:`lower_priority`, :func:`console_jpeg`,
:func:`track` (the child side) and :class:`VisionResults` (the parent side: newest
:class:`~controller.hardware.interface.JpegFrame` and tip, a tracker source for the loop).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import queue
import threading
import time
from collections.abc import Callable

import numpy as np

from controller.control.measurement import TipSample
from controller.hardware.interface import JpegFrame
from controller.kinematics.camera import Intrinsics

log = logging.getLogger(__name__)

__all__ = ["ResultsFeed", "TrackerProcess", "VisionResults", "console_jpeg", "decode_image", "lower_priority",
           "stop_child", "track", "wait_child_ready"]


def lower_priority(nice) -> None:
    """``"idle"``: SCHED_IDLE for this process's threads (falls back to niceness 19); int: niceness."""
    if nice == "idle":
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))  # threads started later inherit it
            return
        except (OSError, AttributeError):
            nice = 19
    if int(nice):
        os.nice(int(nice))


def stop_child(req, proc) -> None:
    """Ask a child process to end (``None`` on its request queue ``req``), then join it, terminating it
    when it has not ended within 2 s."""
    try:
        req.put(None, timeout=0.5)
    except queue.Full:
        pass
    proc.join(timeout=2)
    if proc.is_alive():
        proc.terminate()
        proc.join(timeout=2)


def wait_child_ready(ready: threading.Event, alive: Callable[[], bool], timeout: float) -> bool:
    """Block until a child process's ``ready`` event is set; False when ``alive()`` turns False or
    ``timeout`` [s] passes first."""
    deadline = time.monotonic() + timeout
    while not ready.wait(0.25):
        if not alive() or time.monotonic() > deadline:
            return False
    return True


def console_jpeg(img: np.ndarray, jpeg_width: int) -> tuple[int, int, bytes]:
    """``(width, height, JPEG bytes)`` of ``img`` (BGR uint8) at most ``jpeg_width`` px wide, quality 80."""
    import cv2

    small = img if img.shape[1] <= jpeg_width else cv2.resize(
        img, (jpeg_width, img.shape[0] * jpeg_width // img.shape[1]), interpolation=cv2.INTER_AREA)
    ok, jpeg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 80])
    return small.shape[1], small.shape[0], jpeg.tobytes() if ok else b""


def track(net, img: np.ndarray) -> tuple[float, float, float, bool] | None:
    """``(u, v, confidence, visible)`` of the tracker ``net`` on ``img``, or None without a tracker."""
    if net is None:
        return None
    r = net.predict(img)
    return float(r.u), float(r.v), float(r.confidence), bool(r.visible)


def decode_image(kind: str, data: bytes, width: int = 0, height: int = 0, reduce: int = 1) -> np.ndarray | None:
    """A BGR uint8 image from a frame's bytes (``kind`` "jpeg"/"png" or a raw encoding "bgr8"/"rgb8"/
    "mono8" of ``width``×``height``), ``reduce`` (1 or 2) times smaller; None if it does not decode."""
    import cv2

    if kind in ("jpeg", "png"):
        flag = cv2.IMREAD_REDUCED_COLOR_2 if reduce == 2 else cv2.IMREAD_COLOR
        return cv2.imdecode(np.frombuffer(data, np.uint8), flag)
    ch = 1 if kind == "mono8" else 3
    if len(data) != width * height * ch:
        return None
    img = np.frombuffer(data, np.uint8).reshape(height, width, ch)
    img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR if ch == 1 else cv2.COLOR_RGB2BGR) if kind != "bgr8" else img
    return img if reduce == 1 else cv2.resize(img, (width // reduce, height // reduce), interpolation=cv2.INTER_AREA)


def _reduction(K: Intrinsics) -> int:
    return 2 if K.width >= 1600 else 1


def _decode_worker(req, res, opts: dict) -> None:  # pragma: no cover - child process
    import cv2

    from controller.tracker.capture import next_frame, open_capture
    from controller.tracker.parent_watch import exit_with_parent

    exit_with_parent()  # a parent killed outright must not leave this child running
    lower_priority(opts["nice"])
    K: Intrinsics = opts["K"]
    r = _reduction(K)
    want = (-(-K.width // r), -(-K.height // r))
    net = None
    if opts["tracker"]:
        from controller.tracker.infer import TipTracker
        from controller.tracker.roi import RoiTracker

        net = RoiTracker(TipTracker(opts["weights"], threads=1, K=K))
        net.predict(np.zeros((want[1], want[0], 3), np.uint8))  # the first call allocates
    cap, state, seq = None, {}, 0
    if opts["capture"] is not None:
        device, api = opts["capture"]
        cap = open_capture(device, api)
        if cap is None:
            res.put(("fail", f"cannot open the capture {device!r} (api {api})"))
            return
        fps = cap.get(cv2.CAP_PROP_FPS)
        is_file = isinstance(device, str) and os.path.isfile(device)
        state = {"file": is_file, "period": 1.0 / (fps if 1.0 <= fps <= 240.0 else 32.0), "next": time.monotonic(),
                 "sized": False}
    res.put(("ready", os.getpid()))
    while True:
        if cap is None:
            item = req.get()
            if item is None:
                return
            seq, stamp, kind, data, w, h = item
            img = decode_image(kind, data, w, h, r)
        else:
            try:
                if req.get_nowait() is None:
                    return
            except queue.Empty:
                pass
            full, stamp = next_frame(cap, res, state)
            seq += 1
            if full is None:
                res.put(("bad", seq, "no frame from the capture"))
                time.sleep(0.05)
                continue
            img = full if r == 1 else cv2.resize(full, (full.shape[1] // r, full.shape[0] // r),
                                                 interpolation=cv2.INTER_AREA)
        if img is None or (img.shape[1], img.shape[0]) != want:
            got = "an undecodable image" if img is None else f"a {img.shape[1] * r}x{img.shape[0] * r} image"
            res.put(("bad", seq, f"{got}; the intrinsics say {K.width}x{K.height}"))
            continue
        tip = track(net, img)
        cw, ch, jpeg = console_jpeg(img, opts["jpeg_width"])
        try:
            res.put_nowait((seq, "camera", stamp, time.time(), cw, ch, jpeg, tip))
        except queue.Full:
            pass


class VisionResults:
    """The parent side of a vision child: a thread that takes its results off ``res``.

    Results are ``("ready", pid)``, ``("bad", seq, why)``, ``("size", w, h)`` (a capture's first
    frame), ``("fail", why)`` (the child ends) or ``(seq, kind, stamp, t_wall, w, h, jpeg, tip)``; ``to_time(kind, stamp)`` maps a stamp onto the controller's clock [s].
    :meth:`latest` is the console feed (``FeedSource``), :meth:`tracker` the loop's tracker source.
    """

    def __init__(self, res, to_time: Callable[[str, float], float] = lambda kind, stamp: stamp) -> None:
        self._res, self._to_time = res, to_time
        self._frame: JpegFrame | None = None
        self._tip: tuple[TipSample | None, float | None] = (None, None)
        self.frames = 0  # frames received from the child
        self.bad = 0  # frames the child refused (size, decoding)
        self.first_size: tuple[int, int] | None = None  # a capture's first frame (width, height) [px]
        self.failure: str | None = None
        self.ready = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, daemon=True, name="vision-receive")
        self._thread.start()

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._res.get(timeout=0.2)
            except queue.Empty:
                continue
            except (EOFError, OSError, ValueError):
                return
            if msg[0] == "ready":
                self.ready.set()
            elif msg[0] == "size":
                self.first_size = (msg[1], msg[2])
            elif msg[0] == "fail":
                self.failure = msg[1]
            elif msg[0] == "bad":
                self.bad += 1
                if self.bad == 1 or self.bad % 100 == 0:
                    log.warning("camera frame %d refused: %s (%d so far)", msg[1], msg[2], self.bad)
            else:
                seq, kind, stamp, t_wall, w, h, jpeg, tip = msg
                t = self._to_time(kind, stamp)
                self._frame = JpegFrame(seq, t, t_wall, w, h, jpeg)
                self.frames += 1
                if tip is not None:
                    self._tip = (TipSample(*tip), t)

    def latest(self) -> JpegFrame | None:
        return self._frame

    def tracker(self):
        """A tracker source object for the loop: ``latest() -> (tip | None, frame_t | None)``, ``frames``."""
        outer = self

        class _Source:
            def latest(self):
                return outer._tip

            @property
            def frames(self):
                return outer.frames

        return _Source()

    def stop(self) -> None:
        self._stop.set()


class ResultsFeed:
    """The camera feed (``latest``) and the loop's tracker source (``tracker``) of an object whose
    ``results`` is a :class:`VisionResults`."""

    results: VisionResults

    def latest(self) -> JpegFrame | None:
        return self.results.latest()

    def tracker(self):
        """A tracker source object for the loop: ``latest() -> (tip | None, frame_t | None)``."""
        return self.results.tracker()

    @property
    def frames(self) -> int:
        """Frames received from the child."""
        return self.results.frames


class TrackerProcess(ResultsFeed):
    """Decode + track encoded camera frames in a child process (see the module doc).

    Args:
        camera: ``wait_next(seq, timeout) -> EncodedFrame | None`` and ``close()``; or None with ``capture``.
        capture: ``(device, api)``: the child opens ``cv2.VideoCapture(device, api)`` itself (a device
            index, URL, video file or GStreamer pipeline; api ``"any"``, ``"v4l2"``, ``"gstreamer"``,
            ``"ffmpeg"``) and stamps each frame with ``time.time()`` at capture; a video file is played
            at its frame rate, looping.
        K: the camera's intrinsics (full resolution); frames of another size are refused and counted.
        weights: tracker weights (None: the shipped ones); tracker: run the U-Net (False: feed only).
        jpeg_width: console JPEG width [px]; nice: the child's CPU priority (``"idle"`` or a niceness).
    """

    def __init__(self, camera, K: Intrinsics, weights: str | None = None, tracker: bool = True,
                 jpeg_width: int = 960, nice: int | str = "idle", capture: tuple | None = None) -> None:
        self.camera, self.K = camera, K
        self.kind = "opencv" if capture is not None else "ros2"  # what the setup message calls the source
        ctx = mp.get_context("spawn")
        self._req, res = ctx.Queue(maxsize=1), ctx.Queue(maxsize=4)
        opts = {"K": K, "weights": None if weights is None else str(weights), "tracker": tracker,
                "jpeg_width": jpeg_width, "nice": nice, "capture": capture}
        self._proc = ctx.Process(target=_decode_worker, args=(self._req, res, opts), daemon=True,
                                 name="fovcam-vision")
        self._proc.start()
        self.results = VisionResults(res)
        self.dropped = 0  # frames the child was too busy for
        self._stop = threading.Event()
        self._feeder = threading.Thread(target=self._feed, daemon=True, name="vision-feed")
        if camera is not None:
            self._feeder.start()

    def _feed(self) -> None:
        seq = 0
        while not self._stop.is_set():
            f = self.camera.wait_next(seq, timeout=0.2)
            if f is None:
                continue
            seq = f.seq
            try:
                self._req.put_nowait((f.seq, f.stamp, f.kind, f.data, f.width, f.height))
            except queue.Full:
                self.dropped += 1

    def wait_ready(self, timeout: float = 120.0) -> bool:
        """Block until the child has loaded the network; False when it did not within ``timeout`` [s] or died."""
        return wait_child_ready(self.results.ready, self._proc.is_alive, timeout)

    def wait_first_size(self, timeout: float) -> tuple[int, int] | None:
        """A capture's first frame size (width, height) [px], waiting up to ``timeout`` [s]; None if none came."""
        deadline = time.monotonic() + timeout
        while self.results.first_size is None and time.monotonic() < deadline and self._proc.is_alive():
            time.sleep(0.02)
        return self.results.first_size

    def close(self) -> None:
        self._stop.set()
        if self.camera is not None:
            self.camera.close()
            self._feeder.join(timeout=1)
        stop_child(self._req, self._proc)
        self.results.stop()
