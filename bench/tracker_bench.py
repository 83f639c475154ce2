"""Tracker benchmark: U-Net latency at 576×576 batch 1 (lite and ResNet-18 U-Net), with and without a
busy numpy thread in the same process, plus renderer and pre-processing costs, and the deployed
``TipTracker.predict`` (full-resolution frame in, pixel out) while the real 250 Hz control loop
runs in a thread of the same process, and the region-of-interest path (:mod:`controller.tracker.roi`)
against it, interleaved (:func:`roi_vs_full`; alone: ``python -m bench.tracker_bench roi``).

``run() -> dict`` (JSON-able). Times are medians in ms; fps = 1000 / ms. Models run as deployed by
:class:`~controller.tracker.infer.TipTracker`: BN folded, channels_last, ``torch.inference_mode``.
"""

from __future__ import annotations

import threading
import time


def _median_ms(fn, n: int, warmup: int = 5) -> float:
    import numpy as np

    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts) * 1e3)


class _Busy:
    """A second Python thread doing numpy work (64×64 matmuls + small DQ-sized ops) until stopped."""

    def __enter__(self):
        import numpy as np

        self.stop = threading.Event()
        self.iters = 0

        def work():
            a = np.random.default_rng(0).standard_normal((64, 64))
            while not self.stop.is_set():
                a = np.tanh(a @ a.T * 1e-2)
                self.iters += 1

        self.t = threading.Thread(target=work, daemon=True)
        self.t.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.t.join()


def _net_ms(name: str, threads: int, bf16: bool, n: int, busy: bool = False) -> float:
    import torch

    from controller.tracker import models
    from controller.tracker.infer import fold_bn

    torch.set_num_threads(threads)
    m = fold_bn(models.build(name).eval()).to(memory_format=torch.channels_last)
    x = torch.randn(1, 3, 576, 576).contiguous(memory_format=torch.channels_last)

    def step():
        with torch.inference_mode(), torch.autocast("cpu", torch.bfloat16, enabled=bf16):
            m(x)

    if busy:
        with _Busy():
            return _median_ms(step, n)
    return _median_ms(step, n)


def roi_vs_full(trk, frame, n: int = 50, refresh: int = 16) -> dict:
    """``trk.predict`` (full frame) vs :class:`~controller.tracker.roi.RoiTracker` on a frame whose tip it
    tracks, interleaved call by call (full, window-only, amortised, full, ...) so that load on a shared
    machine hits all alike. ``window_ms``: the window path alone (``refresh=0``, median); ``amortised_ms``:
    the deployed rules (a full frame every ``refresh``-th call; mean over ``n`` calls, so those count).
    Times in ms; ``ratio_*`` = full / ROI."""
    import numpy as np

    from controller.tracker.roi import RoiTracker

    win, amo = RoiTracker(trk, refresh=0), RoiTracker(trk, refresh=refresh)
    calls = [trk.predict, win.predict, amo.predict]
    for f in calls:  # warm-up; the ROI trackers lock on
        f(frame)
        f(frame)
    ts: list[list[float]] = [[], [], []]
    for _ in range(n):
        for k, f in enumerate(calls):
            t = time.perf_counter()
            f(frame)
            ts[k].append(1e3 * (time.perf_counter() - t))
    full, w, a = (np.asarray(t) for t in ts)
    return {"n": n, "window": win.window, "refresh": refresh, "window_modes": dict(win.counts),
            "full_ms": round(float(np.median(full)), 2), "full_mean_ms": round(float(full.mean()), 2),
            "window_ms": round(float(np.median(w)), 2), "amortised_ms": round(float(a.mean()), 2),
            "ratio_window": round(float(np.median(full) / np.median(w)), 2),
            "ratio_amortised": round(float(full.mean() / a.mean()), 2)}


def _with_control_loop(trk, frames, seconds: float, truth=None) -> dict:
    """``trk.predict`` back to back on ``frames`` (one frame, or a list cycled in order) for ``seconds`` [s]
    while :class:`~controller.runtime.loop.ControlLoop` (real ControllerCore, adaptive, oracle measurements
    at 32 Hz, no bus, no recording) runs at 250 Hz in a thread of this process; frames/s of the tracker and
    the loop's ticks and overruns. ``truth``: each frame's true tip (u, v) [px], for the error figures
    (``within_20px``: flagged visible and within 20 px; ``median_px`` over the frames flagged visible)."""
    import numpy as np

    from controller.cli.stack import sim_core
    from controller.runtime.loop import ControlLoop
    from controller.sim.world import OracleTrackerSource, SimDriver, SimWorld

    frames = frames if isinstance(frames, list) else [frames]
    w = SimWorld(0, "typical")
    core, driver = sim_core(w, "adaptive"), SimDriver(w, 1 / 250)
    loop = ControlLoop(core, driver, tracker=OracleTrackerSource(driver), record=None)
    stats: dict = {}
    th = threading.Thread(target=lambda: stats.update(loop.run(seconds + 1.0)), name="control-loop", daemon=True)
    th.start()
    time.sleep(1.0)  # the loop warmed up its core (ControlLoop.run) and is at its rate
    n, errs, t0 = 0, [], time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        r = trk.predict(frames[n % len(frames)])
        if truth is not None:
            u, v = truth[n % len(frames)]
            errs.append(float(np.hypot(r.u - u, r.v - v)) if r.visible else float("inf"))
        n += 1
    dt = time.perf_counter() - t0
    th.join()
    out = {"seconds": round(dt, 2), "frames": n, "fps": round(n / dt, 1), "loop_ticks": stats.get("ticks"),
           "loop_overruns": stats.get("overruns"), "adaptation_updates": core.ctrl.updates}
    if errs:
        e = np.asarray(errs)
        out |= {"within_20px": round(float(np.mean(e <= 20.0)), 4),
                "median_px": round(float(np.median(e[np.isfinite(e)])), 2) if np.isfinite(e).any() else None}
    if hasattr(trk, "counts"):
        out["modes"] = dict(trk.counts)
    return out


def run(quick: bool = False) -> dict:
    import numpy as np

    from controller.tracker.dataset import sample_poses
    from controller.tracker.infer import has_amx
    from controller.tracker.render import Style, TextureBank, render_scene

    n_lite, n_r18 = (10, 2) if quick else (40, 5)
    out: dict = {"amx_bf16": has_amx(), "input": [576, 576], "batch": 1,
                 "settings": {"channels_last": True, "inference_mode": True, "bn_folded": True,
                              "bf16_autocast": "rows *_bf16_* (AMX-BF16 present: {}); TipTracker default: {}".format(has_amx(), "bf16" if has_amx() else "fp32"),
                              "busy": "*_busy rows: a second Python thread runs numpy work (control-loop stand-in)"},
                 "nets": {}}
    for threads in (2, 1):
        for bf16 in (False, True):
            for busy in (False, True):
                key = f"lite_{'bf16' if bf16 else 'fp32'}_{threads}thr{'_busy' if busy else ''}"
                ms = _net_ms("lite", threads, bf16, n_lite, busy)
                out["nets"][key] = {"ms": round(ms, 2), "fps": round(1000 / ms, 1)}
    for bf16 in (False, True):
        ms = _net_ms("resnet18", 2, bf16, n_r18)
        out["nets"][f"resnet18_{'bf16' if bf16 else 'fp32'}_2thr"] = {"ms": round(ms, 1), "fps": round(1000 / ms, 2)}
    bank = TextureBank.get(11, 2, 512)
    rng = np.random.default_rng(0)
    poses = [sample_poses(rng) for _ in range(20)]
    styles = [Style.random(rng, 2) for _ in range(20)]
    it = iter(range(10**9))

    def render():
        i = next(it) % 20
        render_scene(*poses[i], styles[i], bank, rng=rng)

    out["render_full_res_ms"] = round(_median_ms(render, 20, 2), 2)
    try:
        from controller.tracker.infer import DEFAULT_WEIGHTS, TipTracker

        trk = TipTracker(DEFAULT_WEIGHTS, threads=1)
        frame, _ = render_scene(*poses[0], styles[0], bank, rng=rng)
        out["preprocess_ms"] = round(_median_ms(lambda: trk.preprocess(frame), 20), 2)
        out["predict_end_to_end_ms_1thr"] = round(_median_ms(lambda: trk.predict(frame), 20), 2)
        out["roi_vs_full"] = roi_vs_full(trk, frame, 20 if quick else 50)
        out["predict_bf16"] = trk.bf16
        out["predict_torchscript"] = trk.scripted is not None
        out["threshold"] = trk.threshold
        d = out["nets"]["lite_bf16_1thr_busy" if trk.bf16 else "lite_fp32_1thr_busy"]
        out["default_model_fps_busy_1thr"] = d["fps"]
        loop = _with_control_loop(trk, frame, 5.0 if quick else 20.0)
        out["predict_with_control_loop"] = loop
        out["meets_32fps"] = loop["fps"] >= 32
    except FileNotFoundError:
        pass
    return out


def run_roi(n: int = 50) -> dict:
    """Only :func:`roi_vs_full` on a rendered frame with a visible tip (``python -m bench.tracker_bench roi``)."""
    import numpy as np

    from controller.tracker.dataset import sample_poses
    from controller.tracker.infer import TipTracker
    from controller.tracker.render import Style, TextureBank, render_scene

    rng = np.random.default_rng(0)
    frame, _ = render_scene(*sample_poses(rng), Style.random(rng, 2), TextureBank.get(11, 2, 512), rng=rng)
    return roi_vs_full(TipTracker(threads=1), frame, n)


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run_roi() if sys.argv[1:] == ["roi"] else run(), indent=2))
