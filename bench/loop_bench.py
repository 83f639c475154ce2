"""Benchmark of the controller process: the real loop at 250 Hz with the tracker running on rendered frames.

``run(seconds)`` runs :class:`~controller.runtime.loop.ControlLoop` with the real control core
(:class:`~controller.runtime.core.ControllerCore`, adaptive mode: task QP every tick, adaptation QP on each new
tracked frame), the simulated robots in real time, MCAP session recording, a Zenoh peer on
loopback, and the U-Net tracker on frames rendered by :mod:`controller.tracker.render` (rendered
once before the timed run and replayed at 32 Hz, as a capture card would deliver them: the renderer
stands for the camera hardware). The robot holds the start pose, so the replayed frames match the
true scene. Where the tracker runs (``vision``):

- ``"process"`` (default): in the controller's vision child process
  (:class:`~controller.sim.vision.VisionProcess`, SCHED_IDLE), which also sends the console's
  32 Hz JPEG feed: the layout ``fovcam controller --sim --camera unet`` uses;
- ``"thread"``: in a thread of the loop's own process (:func:`~controller.tracker.source.start_tracker`),
  beside a synthetic JPEG feed: the GIL is shared with the loop.

It reports

- tick start lateness (actual start − deadline) p50 / p99 / max [ms], tick duration p50 / p99 /
  max [ms] and overruns (missed deadlines);
- tracker frames per second and adaptation updates;
- ``state`` publish → subscriber latency [ms] median / p99, measured in a *separate process*
  from the state's publish-time attachment (Unix ns; same host, same clock);
- ``reference_null_loop``: :func:`null_loop`, the same schedule around a tick of fixed CPU work
  that takes the measured median tick time on the idle machine, plus one ``state``-sized Zenoh put
  per tick to its own subscriber process, run right after the loop *while the vision process is
  still running* (the same background load): the overruns and the ``state`` latency that the
  machine itself gives, side by side with the loop's.

``python bench/loop_bench.py [SECONDS]`` prints the result as JSON (``python -m bench loop``: 60 s).
"""

from __future__ import annotations

import json
import os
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


def _nice(v: str):
    return v if v == "idle" else int(v)


def _vision_process(driver, w, n_frames: int = 32):
    """The controller's vision child process on ``n_frames`` replayed frames of the true start pose."""
    from controller.sim.vision import VisionProcess

    vision = VisionProcess(driver, w.platform, w.a_true, source="replay", replay_frames=n_frames,
                           nice=_nice(os.environ.get("VISION_NICE", "idle")))
    if not vision.wait_ready(180):
        vision.close()
        raise RuntimeError("vision process did not start within 180 s")
    return vision.tracker(), vision


def _work_units(n: int) -> float:
    """``n`` units of fixed CPU work (a chain of float operations; ~25 ns each on this machine)."""
    x = 0.5
    for _ in range(n):
        x = x * 0.999 + 0.0005
    return x


def null_loop(seconds: float, rate_hz: float, work_s: float, publish=None) -> dict:
    """The platform's floor: the same scheduling as :meth:`ControlLoop.run` (real-time priority, sleep
    then spin to the deadline) around a tick of *fixed CPU work* that takes ``work_s`` [s] on the
    idle machine (calibrated first), no GC, no other threads of its own. Its overruns come from the
    machine (on a VM: the hypervisor descheduling or slowing the vCPU), not from fovcam;
    ``tick_ms_p99`` shows how much the same work varies. ``publish``: called at the end of each timed
    tick's work (e.g. a Zenoh put), not during calibration.
    """
    import gc

    chunk = 200  # units between clock reads (~5 µs): stalls longer than 0.5 ms are seen

    def chunks(n: int) -> float:  # the tick's body; returns the longest gap between clock reads [s]
        last, worst = time.perf_counter(), 0.0
        for _ in range(0, n, chunk):
            _work_units(chunk)
            now = time.perf_counter()
            worst, last = max(worst, now - last), now
        return worst

    def schedule(duration: float, n_units: int, publish=None):
        late, dur, overruns, stalls = [], [], 0, []
        t0 = next_t = time.perf_counter()
        while time.perf_counter() - t0 < duration:
            delay = next_t - time.perf_counter()
            if delay > spin:
                time.sleep(delay - spin)
            while time.perf_counter() < next_t:
                pass
            begin = time.perf_counter()
            late.append(begin - next_t)
            worst = chunks(n_units)
            if worst > 0.0005:
                stalls.append(worst)  # 200 units took > 0.5 ms: the thread did not run for a while
            if publish is not None:
                publish()
            next_t += period
            end = time.perf_counter()
            dur.append(end - begin)
            if end > next_t:
                missed = int((end - next_t) // period) + 1
                overruns += missed
                next_t += missed * period
        return late, dur, overruns, stalls

    from controller.runtime.realtime import enter_realtime, leave_realtime
    from controller.settings import from_env

    rt = enter_realtime(from_env(os.environ).rt_priority)
    enabled = gc.isenabled()
    gc.disable()
    period, spin = 1.0 / rate_hz, 0.0002 if rt else 0.0005
    try:
        n_units = 20_000
        for _ in range(3):  # calibrate on the schedule itself (a tick after a sleep runs slower than a hot loop)
            n_units = max(chunk, int(n_units * work_s / float(np.median(schedule(0.4, n_units)[1]))))
        late, dur, overruns, stalls = schedule(seconds, n_units, publish)
    finally:
        if enabled:
            gc.enable()
        if rt:
            leave_realtime()
    ticks = len(dur)
    late_ms, dur_ms = np.asarray(late) * 1e3, np.asarray(dur) * 1e3
    return {"seconds": seconds, "work_ms": work_s * 1e3, "work_units": n_units, "realtime": rt, "ticks": ticks,
            "overruns": overruns, "tick_ms_p50": _pct(dur_ms, 50), "tick_ms_p99": _pct(dur_ms, 99),
            "tick_ms_max": float(dur_ms.max()), "lateness_ms_p99": _pct(late_ms, 99),
            "lateness_ms_max": float(late_ms.max()), "stalls_over_0.5ms": len(stalls),
            "stall_ms_max": float(max(stalls) * 1e3) if stalls else 0.0}


def _tracker_thread(driver, w, n_frames: int = 32):
    """Tracker thread in this process on ``n_frames`` frames rendered at the true start pose, stamped with sim time."""
    from controller.hardware.camera import ReplayCamera
    from controller.kinematics.model import evaluate_model
    from controller.sim.camera import SimCamera
    from controller.tracker import load_tracker
    from controller.tracker.source import start_tracker

    m = evaluate_model(w.platform, w.q0, w.a_true)
    cam = SimCamera(lambda t: (m.pose(1), m.pose(0)), seed=0)
    frames = [cam.render_at(k / 32.0, k) for k in range(n_frames)]
    replay = ReplayCamera([f.image for f in frames], 32.0, clock=lambda: driver.sim.t, truths=[f.truth for f in frames])
    net = load_tracker(threads=1)
    net.predict(frames[0].image)  # warm up (first call allocates)
    return start_tracker(replay, net.predict, nice=int(os.environ.get("TRACKER_NICE", "0")))


def _subscriber(endpoint: str, key: str) -> subprocess.Popen:
    """A subscriber to ``key`` in another process (:data:`SUBSCRIBER`), declared and ready."""
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, endpoint, key], stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, text=True)
    if sub.stdout.readline().strip() != "ready":
        sub.kill()
        raise RuntimeError("subscriber process did not start")
    time.sleep(0.5)  # let the declaration propagate
    return sub


def _latencies(sub: subprocess.Popen) -> list[float]:
    """Stop a :func:`_subscriber` and return its publish → receive latencies [ms]."""
    sub.stdin.close()
    return json.loads(sub.stdout.readline())


def _stop(sub: subprocess.Popen | None) -> None:
    if sub is not None:
        if sub.poll() is None:
            sub.kill()
        sub.wait(timeout=10)


def _reference(session, keys, payload: str, seconds: float, rate_hz: float, work_s: float, endpoint: str) -> dict:
    """:func:`null_loop` with one put of ``payload`` per tick (the loop's ``state`` publisher settings)
    to a subscriber in another process; adds its ``state``-sized latency median / p99 [ms]."""
    import zenoh

    from controller.bus.session import JsonPublisher

    pub = JsonPublisher(session, f"fovcam/{keys.system}/reference/state", priority=zenoh.Priority.REAL_TIME)
    sub = None
    try:
        sub = _subscriber(endpoint, pub.key)
        ref = null_loop(seconds, rate_hz, work_s, lambda: pub.put(
            payload, attachment=time.time_ns().to_bytes(8, "little", signed=True)))
        lat = _latencies(sub)
    finally:
        _stop(sub)
        pub.undeclare()
    ref.update({"payload_bytes": len(payload), "state_msgs_received": len(lat),
                "state_latency_ms_median": _pct(lat, 50), "state_latency_ms_p99": _pct(lat, 99)})
    return ref


def _targets(r: dict) -> dict:
    return {"lateness_p99_le_1ms": r["lateness_ms_p99"] <= 1.0, "zero_overruns": r["overruns"] == 0,
            "state_latency_p99_le_2ms": r["state_latency_ms_p99"] <= 2.0}


def run(seconds: float = 60.0, rate_hz: float = 250.0, record: bool = True, tracker: bool = True,
        vision: str | None = None, reference: bool = True) -> dict:
    """Run the loop for ``seconds`` [s] at ``rate_hz`` [Hz]; returns timing, tracker and latency stats.

    ``vision``: ``"process"`` (default, ``$FOVCAM_BENCH_VISION``): camera + U-Net in the vision child
    process, as ``fovcam controller --camera unet`` runs them; ``"thread"``: the U-Net in a thread of
    this process beside a synthetic JPEG feed. ``reference``: then run :func:`null_loop` for as long,
    with the tracker still running (see the module doc).
    """
    vision = vision or os.environ.get("FOVCAM_BENCH_VISION", "process")
    if vision not in ("process", "thread"):
        raise ValueError(f"vision must be 'process' or 'thread', got {vision!r}")
    from controller.bus.session import open_session
    from controller.cli.stack import sim_core
    from controller.runtime.loop import ControlLoop
    from controller.settings import from_env
    from controller.sim.synthetic import NullTracker, SyntheticCamera
    from controller.sim.world import SimDriver, SimWorld

    sys.setswitchinterval(float(os.environ.get("SWI", "0.0005")))  # as in `fovcam controller`
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    session = open_session(listen=True, endpoint=endpoint)
    w = SimWorld(0, "typical")
    core, driver = sim_core(w, "adaptive"), SimDriver(w, 1 / rate_hz)
    if tracker and vision == "process":
        tip_source, camera = _vision_process(driver, w)
    else:
        tip_source = _tracker_thread(driver, w) if tracker else NullTracker()
        camera = SyntheticCamera()
    runs = tempfile.TemporaryDirectory(prefix="fovcam-bench-")
    loop = ControlLoop(core, driver, tracker=tip_source, camera=camera, rate_hz=rate_hz, system="bench",
                       record="session" if record else None, runs_dir=runs.name,
                       rt_priority=from_env(os.environ).rt_priority)
    loop.attach_bus(session)
    sub, ref = None, None
    try:
        sub = _subscriber(endpoint, loop.keys.state)
        loop.timing_log = []  # every tick for the statistics (the loop's own windows stay one second long)
        frames0 = getattr(tip_source, "frames", 0)
        updates0 = core.ctrl.updates
        stats = loop.run(seconds)
        frames = getattr(tip_source, "frames", 0) - frames0
        late_ms, dur_ms = (np.asarray(loop.timing_log).reshape(-1, 2) * 1e3).T
        lat = _latencies(sub)
        if reference:  # the machine's own floor, side by side: same period, work, put and background
            ref = _reference(session, loop.keys, loop.last_state.to_json(), seconds, rate_hz,
                             _pct(dur_ms, 50) * 1e-3, endpoint)
            ref["background"] = ("the vision process (U-Net on replayed frames)" if tracker and vision == "process"
                                 else "the tracker thread" if tracker else "none")
    finally:
        _stop(sub)
        if hasattr(tip_source, "close"):
            tip_source.close()
        loop.close()
        camera.close()
        session.close()
        runs.cleanup()
    out = {
        "seconds": seconds, "rate_hz": rate_hz, "record": record,
        "tracker": ("unet in the vision process" if vision == "process" else "unet thread in this process")
        + ", replayed rendered frames" if tracker else "none",
        "ticks": stats["ticks"], "achieved_hz": stats["ticks"] / stats["wall_s"],
        "overruns": stats["overruns"],
        "lateness_ms_p50": _pct(late_ms, 50), "lateness_ms_p99": _pct(late_ms, 99),
        "lateness_ms_max": float(late_ms.max()) if late_ms.size else float("nan"),
        "tick_ms_p50": _pct(dur_ms, 50), "tick_ms_p99": _pct(dur_ms, 99),
        "tick_ms_max": float(dur_ms.max()) if dur_ms.size else float("nan"),
        "tracker_fps": frames / stats["wall_s"], "adaptation_updates": core.ctrl.updates - updates0,
        "state_msgs_received": len(lat), "state_latency_ms_median": _pct(lat, 50),
        "state_latency_ms_p99": _pct(lat, 99),
    }
    out["meets_targets"] = _targets(out)
    if ref is not None:
        ref["meets_targets"] = _targets(ref)
        out["reference_null_loop"] = ref
    return out


if __name__ == "__main__":
    print(json.dumps(run(float(sys.argv[1]) if len(sys.argv) > 1 else 60.0), indent=2))
