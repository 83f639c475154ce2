"""Load through the router topology: many telemetry WebSockets + MJPEG viewers on one server.

``run(seconds=60, ws_viewers=50, mjpeg_viewers=10)`` starts ``fovcam router`` + ``fovcam controller
--sim`` (recording off) + one ``fovcam server`` (viser on, as deployed), all separate processes and
Zenoh clients of the router (tests/deploy/topology.py), connects the viewers from asyncio in this
process, lets them warm up for ``warmup_s`` and then measures over ``seconds``:

- telemetry messages/s and MJPEG frames/s per viewer (min, median);
- the server's resident memory [MiB], sampled every second: at the end of the warm-up, at the end,
  max, and the growth after warm-up [%];
- the ``events`` key: an operator toggles the mode through the server every 0.5 s (one event
  each); the events the server received in the window are checked for sequence gaps, their count
  against the accepted toggles, and the server's own ``events_lost`` counter;
- the controller's loop overruns and ticks in the window (from its published state);
- CPU [% of one core] of the server, controller, router and of the viewers (this process).

``python -m bench load`` runs the 60 s figure; tests/deploy/test_load.py a shorter window.
"""

from __future__ import annotations

import asyncio
import os
import statistics
import tempfile
import time
from pathlib import Path

from bench.console_bench import _mjpeg, _proc_cpu_s, _proc_mem_mib, _ws
from tests.deploy.topology import VIEWER, Topology

MODE_EVERY_S = 0.5


def _rss_mib(pid: int) -> float:
    return _proc_mem_mib(pid)["VmRSS"]


class Window:
    """Counters of one process set at the start of the window; :meth:`close` turns them into rates."""

    def __init__(self, topo: Topology):
        self.topo, self.t0 = topo, time.monotonic()
        self.pids = {name: p.pid for name, p in topo.processes().items()}
        self.pids["viewers"] = os.getpid()
        self.cpu0 = {name: _proc_cpu_s(pid) for name, pid in self.pids.items()}
        self.state0 = topo.state(0)["state"]
        self.health0 = topo.get(0, "/api/v1/health")

    def close(self) -> dict:
        dt = time.monotonic() - self.t0
        s1, h1 = self.topo.state(0)["state"], self.topo.get(0, "/api/v1/health")
        ticks = s1["tick"] - self.state0["tick"]
        overruns = s1["overruns"] - self.state0["overruns"]
        return {
            "measured_s": round(dt, 2),
            "ticks": ticks,
            "tick_rate_hz": round(ticks / dt, 1),
            "overruns": overruns,
            "overrun_fraction": round(overruns / max(1, ticks), 4),
            "lateness_p99_ms_end": round(s1["lateness_p99_s"] * 1e3, 3),
            "events_lost_server": h1["events_lost"] - self.health0["events_lost"],
            "state_rate_hz": h1["state_rate_hz"],
            "camera_rate_hz": h1["camera_rate_hz"],
            "cpu_percent_of_one_core": {name: round(100 * (_proc_cpu_s(pid) - self.cpu0[name]) / dt, 1)
                                        for name, pid in self.pids.items()},
        }


def _toggle_modes(topo: Topology, stop: asyncio.Event) -> dict:
    """Thread: take the lease and flip the mode every MODE_EVERY_S (deadline-paced) until ``stop``;
    counts the requests and the accepted replies."""
    out = {"sent": 0, "accepted": 0}
    topo.post(0, "/api/v1/lease")
    mode, next_t = topo.state(0)["state"]["mode"], time.monotonic()
    try:
        while not stop.is_set():
            mode = "adaptive" if mode == "kinematic" else "kinematic"
            status, _ = topo.post(0, "/api/v1/mode", {"mode": mode})
            out["sent"] += 1
            out["accepted"] += status == 200
            next_t += MODE_EVERY_S
            time.sleep(max(0.0, next_t - time.monotonic()))
    finally:
        topo.request(0, "DELETE", "/api/v1/lease")
    return out


def _event_check(events: list[dict], seq0: int, toggles: dict) -> dict:
    """Sequence gaps among the events after ``seq0`` and the mode events against accepted toggles."""
    seqs = sorted(e["seq"] for e in events if e["seq"] > seq0)
    gaps = sum(b - a - 1 for a, b in zip(seqs, seqs[1:], strict=False))
    modes = sum(1 for e in events if e["seq"] > seq0 and e["kind"] == "mode")
    return {"events": len(seqs), "event_seq_gaps": gaps, "mode_events": modes,
            "mode_toggles_sent": toggles["sent"], "mode_toggles_accepted": toggles["accepted"]}


async def _baseline(topo: Topology, seconds: float) -> dict:
    """Overruns over ``seconds`` with no viewer connected (what the machine does on its own)."""
    if seconds <= 0:
        return {}
    w = await asyncio.to_thread(Window, topo)
    await asyncio.sleep(seconds)
    b = await asyncio.to_thread(w.close)
    return {"baseline_s": b["measured_s"], "baseline_overruns": b["overruns"],
            "baseline_overrun_fraction": b["overrun_fraction"], "baseline_tick_rate_hz": b["tick_rate_hz"]}


async def _measure(topo: Topology, seconds: float, ws_viewers: int, mjpeg_viewers: int, warmup_s: float,
                   baseline_s: float) -> dict:
    port, server_pid = topo.ports[0], topo.servers[0].pid
    baseline = await _baseline(topo, baseline_s)
    stop, stop_toggles = asyncio.Event(), asyncio.Event()
    msgs, frames = [0] * ws_viewers, [0] * mjpeg_viewers
    tasks = [asyncio.create_task(_ws(port, stop, msgs, i, VIEWER)) for i in range(ws_viewers)]
    tasks += [asyncio.create_task(_mjpeg(port, stop, frames, i, VIEWER)) for i in range(mjpeg_viewers)]
    await asyncio.sleep(warmup_s)
    viewers_up = (await asyncio.to_thread(topo.get, 0, "/api/v1/health"))
    seq0 = max((e["seq"] for e in await asyncio.to_thread(topo.get, 0, "/api/v1/events?n=500")), default=-1)
    m0, f0 = list(msgs), list(frames)
    window = await asyncio.to_thread(Window, topo)
    toggler = asyncio.create_task(asyncio.to_thread(_toggle_modes, topo, stop_toggles))
    rss = [_rss_mib(server_pid)]
    while time.monotonic() - window.t0 < seconds:
        await asyncio.sleep(1.0)
        rss.append(_rss_mib(server_pid))
    m1, f1, dt = list(msgs), list(frames), time.monotonic() - window.t0
    stop_toggles.set()
    toggles = await toggler
    await asyncio.sleep(0.5)  # the last event reaches the server
    res = await asyncio.to_thread(window.close)
    stop.set()
    errors = [r for r in await asyncio.gather(*tasks, return_exceptions=True) if isinstance(r, BaseException)]
    events = await asyncio.to_thread(topo.get, 0, "/api/v1/events?n=500")
    mps = [(b - a) / dt for a, b in zip(m0, m1, strict=False)]
    fps = [(b - a) / dt for a, b in zip(f0, f1, strict=False)]
    res.update(_event_check(events, seq0, toggles), **baseline)
    res.update({
        "ws_viewers_connected": viewers_up["telemetry_clients"],
        "mjpeg_viewers_connected": viewers_up["mjpeg_clients"],
        "telemetry_hz_min": round(min(mps), 2), "telemetry_hz_median": round(statistics.median(mps), 2),
        "mjpeg_fps_min": round(min(fps), 2) if fps else None,
        "mjpeg_fps_median": round(statistics.median(fps), 2) if fps else None,
        "server_rss_mib_after_warmup": rss[0], "server_rss_mib_end": rss[-1], "server_rss_mib_max": max(rss),
        "server_rss_growth_percent": round(100 * (rss[-1] - rss[0]) / rss[0], 2),
        "viewer_errors_at_close": len(errors),
    })
    return res


def run(seconds: float = 60, ws_viewers: int = 50, mjpeg_viewers: int = 10, warmup_s: float = 10.0,
        baseline_s: float = 10.0, viser: bool = True, reference: bool = True, workdir: Path | None = None) -> dict:
    """The load figure over ``seconds`` [s] after a ``baseline_s`` [s] window without viewers and
    ``warmup_s`` [s] of connected viewers (plus ~10 s start-up); ``reference``: first run
    :func:`bench.loop_bench.null_loop` for ``seconds`` on the idle machine. ``workdir``: where the
    processes' configs and logs go (default a new ``fovcam-load-*`` folder in the temp dir, kept to read)."""
    from bench.console_bench import REFERENCE_WORK_S
    from bench.loop_bench import null_loop

    # the machine's own floor, before anything starts (same period, about the controller's work per tick)
    reference = null_loop(seconds, 250.0, REFERENCE_WORK_S) if reference else None
    workdir = Path(tempfile.mkdtemp(prefix="fovcam-load-")) if workdir is None else Path(workdir)
    with Topology(workdir, servers=1, viser=viser) as topo:
        res = asyncio.run(_measure(topo, seconds, ws_viewers, mjpeg_viewers, warmup_s, baseline_s))
        nice = topo.controller_nice
    res.update(
        seconds=seconds, warmup_s=warmup_s, ws_viewers=ws_viewers, mjpeg_viewers=mjpeg_viewers, viser=viser,
        cpu_count=os.cpu_count(), controller_nice=nice, reference_null_loop=reference,
        load_average=[round(x, 2) for x in os.getloadavg()],
        pass_telemetry=res["telemetry_hz_min"] >= 25,
        pass_memory=res["server_rss_growth_percent"] <= 10,
        pass_events=res["event_seq_gaps"] == 0 and res["events_lost_server"] == 0
        and res["mode_events"] == res["mode_toggles_accepted"],
        pass_overruns=res["overruns"] == 0,
    )
    return res
