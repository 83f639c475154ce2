"""Hardware-in-the-loop on loopback: ``fovcam twin``, ``fovcam controller --rig rigs/paper.toml`` (hardware
mode: ROS 2 driver and camera, U-Net tracker) and ``fovcam server`` as separate processes on an
authenticated bus. A REST client takes the lease, switches to adaptive, uploads the paper's circle as
CSV and starts it; the twin's truth says whether the real tip stays in the real FoV. Then the twin is
killed (SIGKILL): the controller's watchdog must fault and command zero within 100 ms."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import httpx
import numpy as np
import pytest

from controller.bus.keys import Keys
from controller.bus.session import open_session
from controller.control.trajectory import circle
from controller.hardware.cdr import Float64MultiArrayMsg
from controller.rig import load_rig
from tests.controller.zenoh_util import authenticated_bus, free_port
from tests.deploy.procs import REPO, fovcam, stop, tail

RIG = REPO / "rigs" / "paper.toml"
KEYS = Keys("sim")
TOKEN = "hil-operator-token-aaaaaaaaaaaa"
RUN_S, SETTLE_S = 60.0, 5.0


class Recorder:
    """(monotonic receive time, decoded payload) of every sample on ``key`` of ``session``."""

    def __init__(self, session, key: str, decode) -> None:
        self.items: list[tuple[float, object]] = []
        self.lock = threading.Lock()

        def cb(sample):
            v = decode(sample.payload.to_bytes())
            with self.lock:
                self.items.append((time.monotonic(), v))

        self.sub = session.declare_subscriber(key, cb)

    def since(self, t0: float) -> list[tuple[float, object]]:
        with self.lock:
            return [x for x in self.items if x[0] >= t0]


def wait_for(pred, timeout_s: float, what: str, logs=()):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}\n" + "\n".join(tail(p) for p in logs))


def descendants(pid: int) -> set[int]:
    """``pid`` and every process below it (Linux /proc)."""
    parent = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    parent[int(d)] = int(f.read().rpartition(")")[2].split()[1])
            except OSError:
                pass
    out, todo = {pid}, [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p and c not in out]
        out.update(kids)
        todo += kids
    return out


@pytest.mark.slow
def test_twin_hardware_mode_adaptive_circle_and_twin_kill(tmp_path):
    ep, truth_ep, port = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}", free_port()
    logs = [tmp_path / n for n in ("twin.log", "controller.log", "server.log")]
    procs, sessions = [], []
    with authenticated_bus("sim", ep):
        try:
            twin = fovcam("twin", "--rig", str(RIG), "--mismatch", "typical", "--seed", "0", "--endpoint", ep,
                          "--truth-listen", truth_ep, log=logs[0])
            procs.append(twin)
            observer = open_session(listen=False, endpoint=truth_ep)  # the twin's truth, a plain peer of it
            sessions.append(observer)
            truth = Recorder(observer, KEYS.twin_truth, json.loads)
            wait_for(lambda: truth.since(0.0), 90, "the twin's truth", logs)
            ctrl = fovcam("controller", "--rig", str(RIG), "--endpoint", ep, "--record", "off",
                          env={"FOVCAM_RUNS_DIR": str(tmp_path / "runs")}, log=logs[1])
            procs.append(ctrl)
            server = fovcam("server", "--endpoint", ep, "--port", str(port), "--no-viser",
                            env={"FOVCAM_OPERATOR_TOKEN": TOKEN}, log=logs[2])
            procs.append(server)
            console = open_session(listen=False, endpoint=ep, role="console")
            robot_spy = open_session(listen=False, endpoint=ep, role="robot")  # what the robots receive
            sessions += [console, robot_spy]
            events = Recorder(console, KEYS.events, json.loads)
            spec = load_rig(RIG).driver
            commands = [Recorder(robot_spy, k, lambda b: Float64MultiArrayMsg.decode(b).data) for k in spec.command_keys]

            api = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", headers={"Authorization": f"Bearer {TOKEN}"},
                               timeout=10.0)

            def health():
                try:
                    h = api.get("/health").json()
                except httpx.HTTPError:
                    return None
                return h if h.get("camera") == "ros2" else None

            h = wait_for(health, 120, "the controller's health with its ROS 2 camera", logs)
            assert h["driver"] == "ros2" and h["tracker"] == "unet", h
            # separate processes: no Python object is shared between the twin and the controller
            assert not descendants(twin.pid) & descendants(ctrl.pid)

            assert api.post("/lease").status_code == 200
            time.sleep(2.0)
            if api.get("/state").json()["state"]["estop"]:  # a start-up stall of the joint states latched it
                print("e-stop latched at start:", [e["message"] for _, e in events.since(0.0) if e["level"] == "fault"])
                assert api.post("/estop/reset").json()["accepted"]
            r = api.post("/mode", json={"mode": "adaptive"})
            assert r.status_code == 200 and r.json()["accepted"], r.text
            csv = circle(center=(0.0, 0.0, 0.12), duration=RUN_S + SETTLE_S + 10.0).to_csv()
            r = api.post("/trajectories", content=csv, headers={"Content-Type": "text/csv"})
            assert r.status_code == 201, r.text
            r = api.post(f"/trajectories/{r.json()['id']}/start")
            assert r.status_code == 200 and r.json()["accepted"], r.text
            t_start = time.monotonic()
            time.sleep(RUN_S + SETTLE_S)
            kept = [m["in_real_fov"] for t, m in truth.since(t_start + SETTLE_S) if t <= t_start + SETTLE_S + RUN_S]
            assert len(kept) >= 30 * RUN_S, len(kept)  # ≥ 30 Hz of truth
            ratio = float(np.mean(kept))
            state = api.get("/state").json()["state"]
            faults = [e["message"] for t, e in events.since(t_start) if e["level"] == "fault"]
            print(f"HIL adaptive real-FoV ratio {ratio:.4f} over {len(kept)} truth samples; state mode "
                  f"{state.get('mode')}, motion {state.get('motion')}; faults during the run: {faults}")
            assert state.get("mode") == "adaptive" and state.get("motion") == "running" and not faults, (state, faults)
            assert ratio >= 0.99, (ratio, tail(logs[1]))

            # the twin dies: the watchdog stops the robots (zero command) and says so, within 100 ms
            assert any(np.any(v) for _, v in commands[0].since(time.monotonic() - 1.0)), "no motion before the kill"
            os.kill(twin.pid, signal.SIGKILL)
            t_kill = time.monotonic()
            fault = wait_for(lambda: [(t, e) for t, e in events.since(t_kill) if e.get("level") == "fault"], 5,
                             "a fault event after the kill", logs)
            zero = wait_for(lambda: [t for t, v in commands[0].since(t_kill) if not np.any(v)], 5,
                            "a zero command after the kill", logs)
            print(f"twin SIGKILL -> fault event after {1e3 * (fault[0][0] - t_kill):.1f} ms, zero command after "
                  f"{1e3 * (zero[0] - t_kill):.1f} ms ({fault[0][1].get('message')})")
            assert fault[0][0] - t_kill <= 0.1 and zero[0] - t_kill <= 0.1
        finally:
            for s in sessions:
                s.close()
            for p in reversed(procs):
                stop(p)
