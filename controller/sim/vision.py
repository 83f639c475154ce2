"""Camera + U-Net tracker in a child process: the controller's vision, off the control loop's GIL.

``fovcam controller --sim --camera render|unet`` (and ``fovcam up --camera ...``) and the loop
benchmark run the camera and the tracker here. The child has its own interpreter, so rendering,
JPEG encoding and inference never hold the control loop's GIL, and it runs at a lower CPU priority
(``nice``: ``"idle"``, the default, is Linux ``SCHED_IDLE``: it runs only on CPU time nobody else
wants; an integer is a niceness), so that the loop process's Zenoh and recorder threads, and
subscribers on the same host, win the CPU the moment they wake. Two sources:

- ``"render"``: at 32 Hz of sim time the parent sends the true camera and tip poses, the child
  renders the view (:mod:`controller.tracker.render`, at ``scale`` of 1920×1080 with the same field of
  view) and tracks it; frames are stamped with the sim time of their poses.
- ``"replay"``: the child renders ``replay_frames`` full-resolution frames of a fixed scene once at
  start and replays them at ``rate_hz`` of wall time, as a capture card would deliver them; frames
  are stamped with ``time.perf_counter()`` (CLOCK_MONOTONIC, shared by the processes) at capture,
  and the parent maps the stamp onto the driver's sim time.

Each frame: tracker (U-Net, optional; a :class:`~controller.tracker.roi.RoiTracker`: the network runs on
a 192×192 window of the 576-scale image around the last tip, the full frame on a miss, at a window
edge and every 16th frame) → JPEG (``jpeg_width`` wide, for the console) → parent. Frames
are dropped, never queued, when the child falls behind.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import threading
import time
from dataclasses import replace

import numpy as np

from controller.kinematics.camera import FOCUS_DISTANCE_M
from controller.tracker.process import ResultsFeed, VisionResults, stop_child, wait_child_ready

__all__ = ["VisionProcess"]


def _worker(req, res, opts: dict) -> None:  # pragma: no cover - child process
    from controller.tracker.parent_watch import exit_with_parent
    from controller.tracker.process import console_jpeg, lower_priority, track
    from controller.tracker.render import Style, TextureBank, render_scene

    exit_with_parent()  # a parent killed outright must not leave this child running
    lower_priority(opts["nice"])
    seed = opts["seed"]
    bank, rng = TextureBank.get(seed + 7919, 4), np.random.default_rng(seed)
    style = replace(Style.random(rng, 4), focus_m=opts["focus_m"])  # in focus at the camera's focus distance
    net = None
    if opts["tracker"]:
        from controller.tracker import load_tracker

        net = load_tracker(opts["weights"], threads=1, roi=True)  # 192² window around the last tip (tracker/roi.py)
    replay, period = None, 1.0 / opts["rate_hz"]
    if opts["source"] == "replay":
        x_cam, x_tip = opts["poses"]
        replay = [render_scene(x_cam, x_tip, style, bank, rng=rng)[0] for _ in range(opts["replay_frames"])]
    else:
        from controller.kinematics.camera import DEFAULT_INTRINSICS
        from controller.sim.camera import scaled_intrinsics

        K = scaled_intrinsics(DEFAULT_INTRINSICS, opts["scale"])
    if net is not None:
        net.predict(replay[0] if replay else np.zeros((K.height, K.width, 3), np.uint8))  # first call allocates
    res.put(("ready", os.getpid()))
    seq, next_t = 0, time.perf_counter()
    while True:
        if replay is not None:  # capture card: the next frame at its time; a close request ends it
            try:
                if req.get(timeout=max(0.0, next_t - time.perf_counter())) is None:
                    return
            except queue.Empty:
                pass
            stamp = time.perf_counter()
            next_t = max(next_t + period, stamp - period)  # drop, never queue
            img, kind = replay[seq % len(replay)], "perf"
        else:
            item = req.get()
            if item is None:
                return
            _, stamp, x_cam, x_tip = item
            img, kind = render_scene(x_cam, x_tip, style, bank, K=K, rng=rng)[0], "sim"
        tip = track(net, img)  # 576-scale window or full 576×576 frame; pixels come back at full res
        w, h, jpeg = console_jpeg(img, opts["jpeg_width"])
        try:
            res.put_nowait((seq, kind, stamp, time.time(), w, h, jpeg, tip))
        except queue.Full:
            pass
        seq += 1


class VisionProcess(ResultsFeed):
    """Camera source (``latest() -> JpegFrame``) and tracker source (``tracker().latest() -> (tip, frame_t)``).

    Args:
        driver: the :class:`controller.sim.world.SimDriver` (true poses are read from its simulator;
            replay stamps are mapped onto its sim time).
        platform, a_true: the true model (to compute the true camera and tip poses).
        rate_hz: frames per second (sim time for ``render``, wall time for ``replay``).
        scale: render resolution relative to 1920×1080 (``render``).
        tracker: run the U-Net on each frame (False: camera feed only); ``weights``: its weights file
            (None: the shipped ones; the rig file's ``[camera] tracker_weights`` in ``fovcam controller --sim``).
        source: ``"render"`` or ``"replay"`` (see the module doc); ``replay_frames``: frames rendered
            at the driver's current pose for ``replay``.
        nice: the child's CPU priority: ``"idle"`` (SCHED_IDLE) or a niceness (0: the parent's);
        ``jpeg_width``: console JPEG width [px]; ``focus_m``: the camera's focus distance [m], where the
        rendered frames are sharp (a rig's ``[camera] focus_distance_m``).
    """

    def __init__(self, driver, platform, a_true, rate_hz: float = 32.0, scale: float = 0.5, seed: int = 0,
                 tracker: bool = True, source: str = "render", replay_frames: int = 32, nice: int | str = "idle",
                 jpeg_width: int = 960, weights=None, focus_m: float = FOCUS_DISTANCE_M):
        if nice != "idle" and not isinstance(nice, int):
            raise ValueError(f"nice must be 'idle' or an int, got {nice!r}")
        if source not in ("render", "replay"):
            raise ValueError(f"source must be 'render' or 'replay', got {source!r}")
        self.driver, self.platform, self.a_true = driver, platform, np.asarray(a_true, float)
        self.period = 1.0 / rate_hz
        opts = {"rate_hz": rate_hz, "scale": scale, "seed": seed, "tracker": tracker, "source": source,
                "replay_frames": replay_frames, "nice": nice, "jpeg_width": jpeg_width,
                "weights": None if weights is None else str(weights), "focus_m": float(focus_m)}
        if source == "replay":
            m = self._true_model()
            opts["poses"] = (m.pose(1).copy(), m.pose(0).copy())
        ctx = mp.get_context("spawn")
        self._req, res = ctx.Queue(maxsize=1), ctx.Queue(maxsize=4)
        self._proc = ctx.Process(target=_worker, args=(self._req, res, opts), daemon=True, name="fovcam-vision")
        self._proc.start()
        self.results = VisionResults(res, self._sim_time)
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._feed, daemon=True, name="vision-feed")] if source == "render" else []
        for th in self._threads:
            th.start()

    def _true_model(self):
        from controller.kinematics.model import evaluate_model

        with self.driver._lock:
            q = self.driver.sim.q.copy()
        return evaluate_model(self.platform, q, self.a_true)

    def wait_ready(self, timeout: float = 120.0) -> bool:
        """Block until the child has loaded the network (and rendered the replay frames); False when
        it did not within ``timeout`` [s] or died."""
        return wait_child_ready(self.results.ready, self._proc.is_alive, timeout)

    def _feed(self) -> None:
        from controller.kinematics.model import evaluate_model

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
            # sim time runs at wall rate: sleep most of the way to the next frame, then poll
            time.sleep(min(max(0.002, 0.8 * (next_t - t)), self.period))

    def _sim_time(self, kind: str, stamp: float) -> float:
        if kind == "sim":
            return stamp
        d = self.driver  # replay: CLOCK_MONOTONIC stamp -> sim time, by the driver's last read
        with d._lock:
            return float(d.sim.t + (stamp - d._t_wall))

    def close(self) -> None:
        self._stop.set()
        stop_child(self._req, self._proc)
        self.results.stop()
