"""Benchmark of the controller process: the real loop at 250 Hz with the tracker thread running.

``run(seconds)`` runs :class:`~controller.loop.ControlLoop` with the real control core
(:class:`~controller.system.SimCore`, adaptive mode: task QP every tick, adaptation QP on each new
tracked frame), the simulated robots in real time, the U-Net tracker in its own thread on frames
rendered by :mod:`controller.tracker.render` (rendered once before the timed run and replayed at
32 Hz, as a capture card would deliver them: the renderer stands for the camera hardware and is not
part of the controller process), the console's 32 Hz JPEG feed, MCAP session recording, and a Zenoh
peer on loopback. The robot holds the start pose, so the replayed frames match the true scene.
It reports

- tick start lateness (actual start − deadline) p50 / p99 / max [ms], tick duration p50 / p99 /
  max [ms] and overruns (missed deadlines);
- tracker frames per second and adaptation updates;
- ``state`` publish → subscriber latency [ms] median / p99, measured in a *separate process*
  from the state's publish-time attachment (Unix ns; same host, same clock).

``python bench/loop_bench.py [SECONDS]`` prints the result as JSON (``python -m bench loop``: 60 s).
"""

from __future__ import annotations

import collections
import json
import socket
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np

SUBSCRIBER = textwrap.dedent("""
    import json, sys, time, threading
    from controller.bus.session import open_session
    s = open_session(listen=False, endpoint=sys.argv[1])
    lat, lock = [], threading.Lock()
    def cb(x):
        now = time.time_ns()
        a = x.attachment
        if a is not None:
            with lock:
                lat.append((now - int.from_bytes(a.to_bytes(), "little", signed=True)) * 1e-6)
    sub = s.declare_subscriber(sys.argv[2], cb)
    print("ready", flush=True)
    sys.stdin.readline()  # parent closes stdin when done
    sub.undeclare()
    with lock:
        print(json.dumps(lat), flush=True)
    s.close()
""")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pct(xs, q) -> float:
    return float(np.percentile(xs, q)) if len(xs) else float("nan")


def _tracker(driver, w, n_frames: int = 32):
    """Tracker thread on ``n_frames`` frames rendered at the true start pose, stamped with sim time."""
    from controller.hardware.camera_source import ReplayCamera, SimCamera
    from controller.model import evaluate_model
    from controller.tracker import load_tracker
    from controller.tracker_source import start_tracker

    m = evaluate_model(w.platform, w.q0, w.a_true)
    cam = SimCamera(lambda t: (m.pose(1), m.pose(0)), seed=0)
    frames = [cam.render_at(k / 32.0, k) for k in range(n_frames)]
    replay = ReplayCamera([f.image for f in frames], 32.0, clock=lambda: driver.sim.t, truths=[f.truth for f in frames])
    net = load_tracker(threads=1)
    net.predict(frames[0].image)  # warm up (first call allocates)
    return start_tracker(replay, net.predict, nice=int(__import__("os").environ.get("TRACKER_NICE", "0")))


def run(seconds: float = 60.0, rate_hz: float = 250.0, record: bool = True, tracker: bool = True) -> dict:
    """Run the loop for ``seconds`` [s] at ``rate_hz`` [Hz]; returns timing, tracker and latency stats."""
    from controller.bus.session import open_session
    from controller.loop import ControlLoop
    from controller.synthetic import NullTracker, SyntheticCamera
    from controller.system import SimCore, SimDriver, SimWorld

    sys.setswitchinterval(float(__import__("os").environ.get("SWI", "0.0005")))  # as in `fovcam controller`
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    session = open_session(listen=True, endpoint=endpoint)
    w = SimWorld(0, "typical")
    core, driver = SimCore(w, mode="adaptive"), SimDriver(w, 1 / rate_hz)
    tip_source = _tracker(driver, w) if tracker else NullTracker()
    camera = SyntheticCamera()
    runs = tempfile.TemporaryDirectory(prefix="fovcam-bench-")
    loop = ControlLoop(core, driver, tracker=tip_source, camera=camera, rate_hz=rate_hz, system="bench",
                       record="session" if record else None, runs_dir=runs.name)
    loop.attach_bus(session)
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, endpoint, loop.keys.state], stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, text=True)
    try:
        assert sub.stdout.readline().strip() == "ready"
        time.sleep(0.5)  # let the subscriber's declaration propagate
        loop.lateness = collections.deque()  # keep every tick for the statistics
        loop.durations = collections.deque()
        frames0 = getattr(tip_source, "frames", 0)
        updates0 = core.ctrl.updates
        stats = loop.run(seconds)
        frames = getattr(tip_source, "frames", 0) - frames0
        late_ms = np.asarray(loop.lateness) * 1e3
        dur_ms = np.asarray(loop.durations) * 1e3
        sub.stdin.close()
        lat = json.loads(sub.stdout.readline())
    finally:
        if sub.poll() is None:
            sub.kill()
        sub.wait(timeout=10)
        if hasattr(tip_source, "close"):
            tip_source.close()
        loop.close()
        camera.close()
        session.close()
        runs.cleanup()
    return {
        "seconds": seconds, "rate_hz": rate_hz, "record": record, "tracker": "unet thread, replayed rendered frames"
        if tracker else "none", "ticks": stats["ticks"], "achieved_hz": stats["ticks"] / stats["wall_s"],
        "overruns": stats["overruns"],
        "lateness_ms_p50": _pct(late_ms, 50), "lateness_ms_p99": _pct(late_ms, 99),
        "lateness_ms_max": float(late_ms.max()) if late_ms.size else float("nan"),
        "tick_ms_p50": _pct(dur_ms, 50), "tick_ms_p99": _pct(dur_ms, 99),
        "tick_ms_max": float(dur_ms.max()) if dur_ms.size else float("nan"),
        "tracker_fps": frames / stats["wall_s"], "adaptation_updates": core.ctrl.updates - updates0,
        "state_msgs_received": len(lat), "state_latency_ms_median": _pct(lat, 50),
        "state_latency_ms_p99": _pct(lat, 99),
    }


if __name__ == "__main__":
    print(json.dumps(run(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0), indent=2))
