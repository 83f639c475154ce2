"""Hardware-in-the-loop run: ``fovcam twin``, ``fovcam controller --rig rigs/paper.toml`` (hardware mode: ROS 2
driver and camera, U-Net tracker) and ``fovcam server`` as separate processes on loopback, on an
authenticated bus; a REST client takes the lease, picks the mode, uploads the paper's circle as CSV and
starts it; the twin's truth (``fovcam/<system>/twin/truth``, on its own listening peer session) gives the
real-FoV ratio.

:class:`HilRig` is that set-up (``tests/deploy/test_hil.py`` uses it with its assertions);
``python -m bench hil_fov`` runs the circle for ``HIL_SECONDS`` (60) after ``SETTLE_S`` (5) in each
mode on the same seed, each on a fresh set of processes, and reports the ratios.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "rigs" / "paper.toml"
TOKEN = "hil-operator-token-aaaaaaaaaaaa"
SETTLE_S = 5.0


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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


class HilRig:
    """The three processes, the truth observer, a console and a robot-side spy (what the robots are sent).

    Use as a context manager; ``logs`` (twin, controller, server) lie in ``workdir``. Needs
    ``$FOVCAM_BUS_SECRETS`` set (the processes inherit it); :func:`bus_secrets` makes fresh ones.
    """

    def __init__(self, workdir: Path, seed: int = 0, mismatch: str = "typical", rig: Path = RIG) -> None:
        self.workdir, self.seed, self.mismatch, self.rig = Path(workdir), seed, mismatch, rig
        self.ep, self.truth_ep = f"tcp/127.0.0.1:{_free_port()}", f"tcp/127.0.0.1:{_free_port()}"
        self.port = _free_port()
        self.logs = [self.workdir / n for n in ("twin.log", "controller.log", "server.log")]
        self.procs: dict[str, subprocess.Popen] = {}
        self.sessions = []

    def _start(self, name: str, log: Path, *args: str, env: dict | None = None) -> subprocess.Popen:
        p = subprocess.Popen([sys.executable, "-m", "controller.cli", *args], cwd=ROOT, env=dict(os.environ, **(env or {})),
                             stdout=open(log, "ab"), stderr=subprocess.STDOUT)
        self.procs[name] = p
        return p

    def tail(self) -> str:
        return "\n".join(f"--- {p.name}\n" + (p.read_text(errors="replace")[-2500:] if p.exists() else "(none)")
                         for p in self.logs)

    def wait_for(self, pred, timeout_s: float, what: str):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            v = pred()
            if v:
                return v
            time.sleep(0.05)
        raise TimeoutError(f"timed out waiting for {what}\n{self.tail()}")

    def __enter__(self) -> HilRig:
        import httpx

        from controller.bus.keys import Keys
        from controller.bus.session import open_session
        from controller.hardware.cdr import Float64MultiArrayMsg
        from controller.rig import load_rig

        keys = Keys("sim")
        try:
            self._start("twin", self.logs[0], "twin", "--rig", str(self.rig), "--mismatch", self.mismatch, "--seed",
                        str(self.seed), "--endpoint", self.ep, "--truth-listen", self.truth_ep)
            observer = open_session(listen=False, endpoint=self.truth_ep)  # a plain peer of the twin's truth session
            self.sessions.append(observer)
            self.truth = Recorder(observer, keys.twin_truth, json.loads)
            self.wait_for(lambda: self.truth.since(0.0), 90, "the twin's truth")
            self._start("controller", self.logs[1], "controller", "--rig", str(self.rig), "--endpoint", self.ep,
                        "--record", "off", env={"FOVCAM_RUNS_DIR": str(self.workdir / "runs")})
            self._start("server", self.logs[2], "server", "--endpoint", self.ep, "--port", str(self.port), "--no-viser",
                        env={"FOVCAM_OPERATOR_TOKEN": TOKEN})
            console = open_session(listen=False, endpoint=self.ep, role="console")
            spy = open_session(listen=False, endpoint=self.ep, role="robot")
            self.sessions += [console, spy]
            self.events = Recorder(console, keys.events, json.loads)
            self.commands = [Recorder(spy, k, lambda b: Float64MultiArrayMsg.decode(b).data)
                             for k in load_rig(self.rig).driver.command_keys]
            self.api = httpx.Client(base_url=f"http://127.0.0.1:{self.port}/api/v1",
                                    headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10.0)
            self.health = self.wait_for(self._health, 120, "the controller's health with its ROS 2 camera")
        except BaseException:
            self.__exit__()
            raise
        return self

    def _health(self):
        import httpx

        try:
            h = self.api.get("/health").json()
        except httpx.HTTPError:
            return None
        return h if h.get("camera") == "ros2" else None

    def faults(self, t0: float) -> list[str]:
        return [e["message"] for _, e in self.events.since(t0) if e.get("level") == "fault"]

    def state(self) -> dict:
        return self.api.get("/state").json()["state"]

    def run_circle(self, mode: str, seconds: float, settle_s: float = SETTLE_S) -> dict:
        """Lease, ``mode``, the paper's circle (CSV, long enough) started; after ``settle_s`` the share of
        the twin's truth samples with the real tip in the real FoV over ``seconds``."""
        from controller.control.trajectory import circle

        assert self.api.post("/lease").status_code == 200
        time.sleep(2.0)
        start_faults = self.faults(0.0)
        if self.state()["estop"]:  # a start-up stall of the joint states latched it: the operator resets
            assert self.api.post("/estop/reset").json()["accepted"]
        r = self.api.post("/mode", json={"mode": mode})
        assert r.status_code == 200 and r.json()["accepted"], r.text
        csv = circle(center=(0.0, 0.0, 0.12), duration=seconds + settle_s + 10.0).to_csv()
        r = self.api.post("/trajectories", content=csv, headers={"Content-Type": "text/csv"})
        assert r.status_code == 201, r.text
        r = self.api.post(f"/trajectories/{r.json()['id']}/start")
        assert r.status_code == 200 and r.json()["accepted"], r.text
        t_start = time.monotonic()
        time.sleep(seconds + settle_s)
        window = [m for t, m in self.truth.since(t_start + settle_s) if t <= t_start + settle_s + seconds]
        st = self.state()
        h = self.api.get("/health").json()
        return {"mode": mode, "tracker_rate_hz": h.get("tracker_rate_hz"), "seconds": seconds, "truth_samples": len(window),
                "real_fov_ratio": float(np.mean([m["in_real_fov"] for m in window])) if window else float("nan"),
                "theta_deg_max": max((m["theta_deg"] for m in window), default=float("nan")),
                "motion_at_end": st["motion"], "mode_at_end": st["mode"], "faults_during_run": self.faults(t_start),
                "faults_before_start": start_faults, "overruns": st.get("overruns")}

    def kill_twin(self) -> dict:
        """SIGKILL the twin; the delays [ms] to the controller's first fault event and first all-zero command."""
        os.kill(self.procs["twin"].pid, signal.SIGKILL)
        t_kill = time.monotonic()
        fault = self.wait_for(lambda: [t for t, e in self.events.since(t_kill) if e.get("level") == "fault"], 5,
                              "a fault event after the kill")
        zero = self.wait_for(lambda: [t for t, v in self.commands[0].since(t_kill) if not np.any(v)], 5,
                             "a zero command after the kill")
        return {"fault_ms": 1e3 * (fault[0] - t_kill), "zero_command_ms": 1e3 * (zero[0] - t_kill),
                "moving_before": bool(any(np.any(v) for _, v in self.commands[0].since(t_kill - 1.0)
                                          if _ < t_kill))}

    def __exit__(self, *exc) -> None:
        for s in self.sessions:
            s.close()
        self.sessions = []
        for p in reversed(list(self.procs.values())):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)


class bus_secrets:
    """Fresh bus secrets in a temporary directory, named by ``$FOVCAM_BUS_SECRETS`` inside the block."""

    def __enter__(self):
        from controller.bus.auth import SECRETS_ENV, create_secrets

        self._dir = tempfile.TemporaryDirectory(prefix="fovcam-hil-")
        self._old = os.environ.get(SECRETS_ENV)
        os.environ[SECRETS_ENV] = str(create_secrets("sim", os.path.join(self._dir.name, "bus")).path)
        return self

    def __exit__(self, *exc):
        from controller.bus.auth import SECRETS_ENV

        if self._old is None:
            os.environ.pop(SECRETS_ENV, None)
        else:
            os.environ[SECRETS_ENV] = self._old
        self._dir.cleanup()


def run(seconds: float | None = None, seed: int = 0) -> dict:
    seconds = float(os.environ.get("HIL_SECONDS", 60.0)) if seconds is None else seconds
    out = {"seed": seed, "mismatch": "typical"}
    for mode in ("kinematic", "adaptive"):
        with bus_secrets(), tempfile.TemporaryDirectory(prefix="fovcam-hil-run-") as d, HilRig(Path(d), seed) as rig:
            out[mode] = rig.run_circle(mode, seconds)
    return out


if __name__ == "__main__":
    print(json.dumps(run(float(sys.argv[1]) if len(sys.argv) > 1 else None), indent=2))
