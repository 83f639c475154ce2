"""Router-topology bench: `fovcam router` + `fovcam controller --sim` (client) + an observer client.

``run(seconds=60)`` measures, over ``seconds`` of steady state: ``state`` latency publish -> observer
(attachment = controller publish time, Unix ns; same host so one clock), event sequence gaps
(events are provoked by a mode toggle every 0.5 s; must be 0) and controller loop overruns.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from controller.bus.session import request
from controller.runtime.commands import payload
from tests.deploy.procs import (
    Observer,
    client_config,
    fovcam,
    free_port,
    start_router,
    stop,
    tail,
    write_config,
)


def run(seconds: float = 60) -> dict:
    d = Path(tempfile.mkdtemp(prefix="fovcam-deploy-bench-"))
    ep = f"tcp/127.0.0.1:{free_port()}"
    router = start_router(ep, d / "router.log")
    cfg = write_config(client_config(ep), d / "robot-pc.json5")
    ctrl = fovcam("controller", "--sim", "--zenoh-config", str(cfg), "--record", "off", log=d / "controller.log")
    obs = Observer(ep, keep=10_000_000)
    obs._on_state_orig = obs._on_state
    lat: list[float] = []

    def on_state(s, _orig=obs._on_state_orig):
        now = time.time_ns()
        if s.attachment is not None:
            lat.append((now - int.from_bytes(s.attachment.to_bytes(), "little", signed=True)) / 1e9)
        _orig(s)

    obs._subs.append(obs.session.declare_subscriber(obs.keys.state, on_state))
    try:
        if not obs.wait_flowing(120):
            raise RuntimeError(f"no state from the controller: {tail(d / 'controller.log')}")
        time.sleep(2.0)  # warm-up
        lat.clear()
        st0, ev0, t0 = obs.last(), len(obs.events), time.monotonic()
        modes, i = ("kinematic", "adaptive"), 0
        while time.monotonic() - t0 < seconds:
            request(obs.session, obs.keys.cmd("mode"), payload("mode", mode=modes[i % 2]))
            i += 1
            time.sleep(0.5)
        st1, wall = obs.last(), time.monotonic() - t0
        time.sleep(0.2)
        seqs = [e["seq"] for e in obs.events[ev0:]]
        gaps = sum(b - a - 1 for a, b in zip(seqs, seqs[1:], strict=False) if b != a + 1)
        a = np.array(lat)
        ticks = st1["tick"] - st0["tick"]
        return {"seconds": round(wall, 2), "state_msgs": int(a.size), "state_hz": round(a.size / wall, 1),
                "latency_median_ms": round(float(np.median(a)) * 1e3, 3),
                "latency_p99_ms": round(float(np.percentile(a, 99)) * 1e3, 3),
                "latency_max_ms": round(float(a.max()) * 1e3, 3),
                "events": len(seqs), "event_seq_gaps": int(gaps),
                "ticks": int(ticks), "overruns": int(st1["overruns"] - st0["overruns"]),
                "overrun_fraction": round((st1["overruns"] - st0["overruns"]) / max(1, ticks), 4),
                "lateness_p99_ms": round(st1["lateness_p99_s"] * 1e3, 3)}
    finally:
        obs.close()
        stop(ctrl)
        stop(router)
