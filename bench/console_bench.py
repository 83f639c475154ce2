"""Console fan-out benchmark: N viewers on MJPEG + telemetry WebSocket, on loopback.

``run(seconds=60, viewers=10)`` starts ``fovcam controller --sim`` (250 Hz, 32 Hz synthetic JPEG,
recording off) and ``fovcam server`` (viser on) as separate processes, connects ``viewers`` clients,
each with one MJPEG stream (``/api/v1/camera.mjpeg``) and one telemetry WebSocket
(``/api/v1/ws``), from asyncio in this process, and reports per viewer frames/s and telemetry
messages/s (min / median), the controller's overruns during the window (from
``/api/v1/health``) next to a baseline window with no viewers, and the server's CPU [% of one
core] and resident memory [MiB] from ``/proc``. The controller runs at the priority ``fovcam up``
gives it (SCHED_FIFO 10 where permitted; ``FOVCAM_CONTROLLER_PRIORITY=nice|none`` to compare).

``python bench/console_bench.py [SECONDS]`` prints the result as JSON.
"""

from __future__ import annotations

import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from server.up import controller_priority as _priority

REPO = Path(__file__).resolve().parents[1]
TOKEN = "bench-viewer-token-0123456789"
BOUNDARY = b"--fovcamframe"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _proc_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _proc_mem_mib(pid: int) -> dict:
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(("VmRSS", "VmHWM")):
            out[line.split(":")[0]] = round(int(line.split()[1]) / 1024, 1)
    return out


def _health(port: int) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/v1/health", timeout=2) as r:
        return json.loads(r.read())


async def _mjpeg(port: int, stop: asyncio.Event, counts: list, i: int, token: str = TOKEN) -> None:
    """One MJPEG viewer: counts frame boundaries into ``counts[i]`` until ``stop``."""
    r, w = await asyncio.open_connection("127.0.0.1", port)
    w.write(
        f"GET /api/v1/camera.mjpeg HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        f"Authorization: Bearer {token}\r\n\r\n".encode()
    )
    await w.drain()
    tail = b""
    try:
        while not stop.is_set():
            chunk = await asyncio.wait_for(r.read(65536), 5.0)
            if not chunk:
                break
            buf = tail + chunk
            counts[i] += buf.count(BOUNDARY)
            tail = buf[-(len(BOUNDARY) - 1) :]
    finally:
        w.close()


async def _ws(port: int, stop: asyncio.Event, counts: list, i: int, token: str = TOKEN) -> None:
    """One telemetry WebSocket viewer: counts messages into ``counts[i]`` until ``stop``."""
    import websockets

    async with websockets.connect(
        f"ws://127.0.0.1:{port}/api/v1/ws",
        max_size=None,
        additional_headers={"Authorization": f"Bearer {token}"},
    ) as ws:
        while not stop.is_set():
            await asyncio.wait_for(ws.recv(), 5.0)
            counts[i] += 1


async def _baseline(port: int, seconds: float) -> int:
    """Controller overruns over ``seconds`` with the server up but no viewers (the machine's noise)."""
    h0 = await asyncio.to_thread(_health, port)
    await asyncio.sleep(seconds)
    return (await asyncio.to_thread(_health, port))["loop_overruns"] - h0["loop_overruns"]


async def _measure(port: int, seconds: float, viewers: int, server_pid: int) -> dict:
    base_s = min(seconds, 20.0)
    base = await _baseline(port, base_s)
    stop = asyncio.Event()
    frames, msgs = [0] * viewers, [0] * viewers
    tasks = [asyncio.create_task(_mjpeg(port, stop, frames, i)) for i in range(viewers)]
    tasks += [asyncio.create_task(_ws(port, stop, msgs, i)) for i in range(viewers)]
    await asyncio.sleep(3.0)  # warm-up: connections up, first frames through
    f0, m0 = list(frames), list(msgs)
    h0, cpu0, t0 = await asyncio.to_thread(_health, port), _proc_cpu_s(server_pid), time.monotonic()
    await asyncio.sleep(seconds)
    f1, m1, dt = list(frames), list(msgs), time.monotonic() - t0
    cpu1, h1 = _proc_cpu_s(server_pid), await asyncio.to_thread(_health, port)
    stop.set()
    await asyncio.gather(*tasks, return_exceptions=True)
    fps = [(b - a) / dt for a, b in zip(f0, f1, strict=False)]
    mps = [(b - a) / dt for a, b in zip(m0, m1, strict=False)]
    return {
        "fps_min": round(min(fps), 2),
        "fps_median": round(statistics.median(fps), 2),
        "telemetry_hz_min": round(min(mps), 2),
        "telemetry_hz_median": round(statistics.median(mps), 2),
        "camera_source_hz": h1["camera_rate_hz"],
        "tracker_hz": h1["tracker_rate_hz"],
        "tracker": h1.get("tracker"),
        "state_rate_hz": h1["state_rate_hz"],
        "controller_overruns_during": h1["loop_overruns"] - h0["loop_overruns"],
        "controller_overruns_total": h1["loop_overruns"],
        "server_cpu_percent_of_one_core": round(100 * (cpu1 - cpu0) / dt, 1),
        "server_memory_mib": _proc_mem_mib(server_pid),
        "measured_s": round(dt, 2),
        "baseline_overruns_no_viewers": base,
        "baseline_s": base_s,
    }


#: work per tick of the reference null loop [s]: about the controller's median tick
REFERENCE_WORK_S = 0.0007


def controller_priority() -> None:
    """Child pre-exec: the controller's priority as ``fovcam up`` sets it (SCHED_FIFO 10, else nice −10)."""
    _priority(os.environ.get("FOVCAM_CONTROLLER_PRIORITY", "rt"))


def run(seconds: float = 60, viewers: int = 10, clients_nice: int = 0, camera: str = "synthetic") -> dict:
    """Run the benchmark for ``seconds`` [s] of measurement (plus ~10 s start-up, a ≤ 20 s
    baseline and 3 s warm-up). ``clients_nice`` > 0 lowers this process's (the viewers') priority
    after the children started; it cannot be undone, so use it in a process of its own.
    ``camera``: the controller's ``--camera`` (``unet``: rendered frames and the U-Net in the
    vision process, what ``fovcam up`` runs by default)."""
    import tempfile

    from bench.loop_bench import null_loop

    reference = null_loop(seconds, 250.0, REFERENCE_WORK_S)  # the machine's own floor, before anything starts
    zport, hport = _free_port(), _free_port()
    endpoint = f"tcp/127.0.0.1:{zport}"
    env = dict(
        os.environ,
        FOVCAM_VIEWER_TOKEN=TOKEN,
        FOVCAM_ZENOH_ENDPOINT=endpoint,
        FOVCAM_RUNS_DIR=tempfile.mkdtemp(prefix="console-bench-"),
    )
    env.pop("FOVCAM_TOKENS_FILE", None)
    py = [sys.executable, "-m", "controller.cli"]
    ctrl = subprocess.Popen(
        [*py, "controller", "--sim", "--endpoint", endpoint, "--record", "off", "--camera", camera],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=controller_priority,
    )
    srv = subprocess.Popen(
        [*py, "server", "--endpoint", endpoint, "--port", str(hport)],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                h = _health(hport)
                if h["controller_online"] and h["camera_rate_hz"] > 20:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("console/controller did not come up")
            time.sleep(0.3)
        if clients_nice:  # the viewers stand in for browsers on other machines: keep them behind the server
            os.nice(clients_nice)
        res = asyncio.run(_measure(hport, seconds, viewers, srv.pid))
    finally:
        for p in (srv, ctrl):
            p.send_signal(2)
        for p in (srv, ctrl):
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
    res.update(
        camera=camera,
        viewers=viewers,
        seconds=seconds,
        cpu_count=os.cpu_count(),
        clients_nice=clients_nice,
        reference_null_loop=reference,
        pass_fps=res["fps_min"] >= 30,
        pass_telemetry=res["telemetry_hz_min"] >= 25,
        pass_overruns=res["controller_overruns_during"] == 0,
    )
    return res


if __name__ == "__main__":
    print(
        json.dumps(
            run(
                float(sys.argv[1]) if len(sys.argv) > 1 else 60,
                clients_nice=int(sys.argv[2]) if len(sys.argv) > 2 else 0,
            ),
            indent=2,
        )
    )
