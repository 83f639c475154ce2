"""Benchmark of the controller process plumbing.

``run(seconds)`` runs the real :class:`~controller.loop.ControlLoop` (StubCore, integrator driver,
synthetic 32 Hz JPEG camera, MCAP session recording, Zenoh peer on loopback) at 250 Hz and reports

- tick start lateness (actual start − deadline) p50 / p99 / max [ms] and overruns (missed deadlines);
- ``state`` publish → subscriber latency [ms] median / p99, measured in a *separate process*
  from the state's publish-time attachment (Unix ns; same host, same clock).

``python bench/loop_bench.py [SECONDS]`` prints the result as JSON.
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


def run(seconds: float = 10.0, rate_hz: float = 250.0, record: bool = True) -> dict:
    """Run the loop for ``seconds`` [s] at ``rate_hz`` [Hz]; returns lateness/overrun/latency stats."""
    from controller.bus.session import open_session
    from controller.core import StubCore
    from controller.hardware.integrator import IntegratorDriver
    from controller.loop import ControlLoop
    from controller.synthetic import SyntheticCamera

    sys.setswitchinterval(0.0005)  # as in `fovcam controller`
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    session = open_session(listen=True, endpoint=endpoint)
    camera = SyntheticCamera()
    runs = tempfile.TemporaryDirectory(prefix="fovcam-bench-")
    loop = ControlLoop(StubCore(), IntegratorDriver(16, dt=1 / rate_hz, realtime=True), camera=camera,
                       rate_hz=rate_hz, system="bench", record="session" if record else None, runs_dir=runs.name)
    loop.attach_bus(session)
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, endpoint, loop.keys.state], stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, text=True)
    try:
        assert sub.stdout.readline().strip() == "ready"
        time.sleep(0.5)  # let the subscriber's declaration propagate
        loop.lateness = collections.deque()  # keep every tick for the statistics
        stats = loop.run(seconds)
        late_ms = np.asarray(loop.lateness) * 1e3
        sub.stdin.close()
        lat = json.loads(sub.stdout.readline())
    finally:
        if sub.poll() is None:
            sub.kill()
        sub.wait(timeout=10)
        loop.close()
        camera.close()
        session.close()
        runs.cleanup()
    return {
        "seconds": seconds, "rate_hz": rate_hz, "record": record, "ticks": stats["ticks"],
        "achieved_hz": stats["ticks"] / stats["wall_s"], "overruns": stats["overruns"],
        "lateness_ms_p50": _pct(late_ms, 50), "lateness_ms_p99": _pct(late_ms, 99),
        "lateness_ms_max": float(late_ms.max()) if late_ms.size else float("nan"),
        "state_msgs_received": len(lat), "state_latency_ms_median": _pct(lat, 50),
        "state_latency_ms_p99": _pct(lat, 99),
    }


if __name__ == "__main__":
    print(json.dumps(run(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0), indent=2))
