"""Benchmark: the hardware-mode loop beside ``fovcam twin`` against the sim-mode loop, same run, same machine.

Both run :class:`~controller.runtime.loop.ControlLoop` in this process at 250 Hz for ``seconds``, adaptive,
holding the start pose, on an authenticated bus (fresh secrets), no recording:

- ``hardware``: the hardware mode's stack (:func:`controller.cli.hardware.hardware_stack` on ``rigs/paper.toml``:
  ROS 2 driver, ROS 2 camera, U-Net in the vision child) with ``fovcam twin`` as a separate process
  playing the robots (250 Hz JointStates over CDR) and the camera (32 Hz rendered CompressedImage);
- ``sim``: the simulator's stack (``fovcam controller --sim --camera unet``: sim robots in this process,
  render + U-Net in the vision child).

Each reports missed deadlines (overruns), tick duration p50/p99/max [ms], tick start lateness p99
[ms], tracker frames and fault events; ``ratio`` is hardware / sim. Also the twin's camera cost:
one frame rendered at full resolution against the twin's half-scale render + upscale + JPEG
(:func:`controller.twin.render.render_jpeg`), median of repeats [ms].

``python -m bench hil`` (30 s each; ``HIL_SECONDS`` overrides).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bench.hil_fov import _free_port, bus_secrets

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "rigs" / "paper.toml"


def _stats(loop, faults: int, tracker_frames: int) -> dict:
    lat = np.array([x[0] for x in loop.timing_log]) * 1e3
    dur = np.array([x[1] for x in loop.timing_log]) * 1e3
    return {"ticks": loop.tick, "overruns": loop.overruns, "tick_ms_p50": float(np.percentile(dur, 50)),
            "tick_ms_p99": float(np.percentile(dur, 99)), "tick_ms_max": float(dur.max()),
            "lateness_ms_p99": float(np.percentile(lat, 99)), "tracker_frames": tracker_frames,
            "fault_events": faults}


def _run_loop(core, driver, tracker, camera, session, seconds: float) -> dict:
    from controller.runtime.loop import ControlLoop

    core.set_mode("adaptive")
    loop = ControlLoop(core, driver, tracker=tracker, camera=camera, rate_hz=250.0, record=None)
    loop.attach_bus(session)
    loop.timing_log = []
    try:
        loop.run(seconds)
        faults = sum(1 for e in loop.events if e.level == "fault")
        return _stats(loop, faults, camera.frames if camera is not None else 0)
    finally:
        loop.close()
        if camera is not None:
            camera.close()


def hardware(seconds: float) -> dict:
    from controller.bus.session import open_session
    from controller.cli.hardware import hardware_stack, robot_keys
    from controller.rig import load_rig

    rig = load_rig(RIG)
    ep = f"tcp/127.0.0.1:{_free_port()}"
    twin = subprocess.Popen([sys.executable, "-m", "controller.cli", "twin", "--rig", str(RIG), "--endpoint", ep,
                             "--mismatch", "typical"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            cwd=ROOT)
    try:
        if not twin.stdout.readline().startswith("twin ready"):
            raise RuntimeError("fovcam twin did not start")
        session = open_session(listen=True, endpoint=ep, role="controller", robot_keys=robot_keys(rig))
        try:
            time.sleep(0.5)  # the twin reconnects within 0.25 s
            core, driver, tracker, camera = hardware_stack(rig, session)
            return _run_loop(core, driver, tracker, camera, session, seconds)
        finally:
            session.close()
    finally:
        twin.terminate()
        twin.wait(10)


def sim(seconds: float) -> dict:
    from controller.bus.session import open_session
    from controller.cli.stack import sim_stack
    from controller.sim.world import SimWorld

    session = open_session(listen=True, endpoint=f"tcp/127.0.0.1:{_free_port()}", role="controller")
    try:
        core, driver, tracker, camera = sim_stack(SimWorld(0, "typical"), 1.0 / 250.0, "unet")
        if not camera.wait_ready(180):
            raise RuntimeError("vision process did not start")
        return _run_loop(core, driver, tracker, camera, session, seconds)
    finally:
        session.close()


def render_cost(n: int = 12) -> dict:
    """Median [ms] of one twin frame (half-scale render, upscale, JPEG) and of a full-resolution render + JPEG."""
    from dataclasses import replace

    import cv2

    from controller.kinematics.camera import DEFAULT_INTRINSICS as K
    from controller.kinematics.model import evaluate_model
    from controller.sim.world import SimWorld
    from controller.tracker.render import Style, TextureBank, render_scene
    from controller.twin.render import render_jpeg

    w = SimWorld(0, "typical")
    m = evaluate_model(w.platform, w.q0, w.a_true)
    bank, rng = TextureBank.get(7919, 4), np.random.default_rng(0)
    style = replace(Style.random(rng, 4), jpeg_quality=None)

    def full():
        img = render_scene(m.pose(1), m.pose(0), Style.random(np.random.default_rng(0), 4), bank, K=K, rng=rng)[0]
        return cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 85])[1]

    def twin():
        return render_jpeg(m.pose(1), m.pose(0), style, bank, K, 0.5, rng)

    out = {}
    for name, f in (("full_resolution_ms", full), ("twin_half_scale_ms", twin)):
        f()
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t0)
        out[name] = float(np.median(ts) * 1e3)
    out["ratio"] = out["twin_half_scale_ms"] / out["full_resolution_ms"]
    return out


def run(seconds: float | None = None) -> dict:
    seconds = float(os.environ.get("HIL_SECONDS", 30.0)) if seconds is None else seconds
    with bus_secrets():
        hw = hardware(seconds)
        sm = sim(seconds)
    ratio = {k: (hw[k] / sm[k] if sm[k] else None) for k in ("overruns", "tick_ms_p50", "tick_ms_p99", "lateness_ms_p99")}
    return {"seconds": seconds, "hardware_beside_twin": hw, "sim": sm, "ratio_hardware_over_sim": ratio,
            "twin_camera": render_cost()}


if __name__ == "__main__":
    import json

    print(json.dumps(run(float(sys.argv[1]) if len(sys.argv) > 1 else None), indent=2))
