"""Helpers for the deploy tests: fovcam sub-processes, generated client configs, a state observer."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import json5
import zenoh

from controller.bus.keys import Keys
from tests.controller.zenoh_util import free_port

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"
RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}


def client_config(endpoint: str, base: Path | None = DEPLOY / "zenoh" / "robot-pc.json5") -> dict:
    """deploy/zenoh/robot-pc.json5 with its connect endpoint replaced by ``endpoint`` (TLS removed)."""
    cfg = json5.loads(base.read_text()) if base is not None else {"mode": "client"}
    cfg.setdefault("connect", {})
    cfg["connect"].update({"endpoints": [endpoint], "timeout_ms": -1, "exit_on_failure": False, "retry": RETRY})
    cfg.setdefault("transport", {}).setdefault("link", {}).pop("tls", None)
    cfg["scouting"] = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    return cfg


def write_config(cfg: dict, path: Path) -> Path:
    path.write_text(json.dumps(cfg, indent=1))
    return path


def fovcam(*args: str, env: dict | None = None, log: Path | None = None, nice: int = 0) -> subprocess.Popen:
    """Start ``python -m controller.cli ARGS`` (stdout/stderr to ``log`` or discarded) at ``nice``
    (e.g. −5 as the systemd unit runs the controller; ignored where not permitted)."""
    out = open(log, "ab") if log is not None else subprocess.DEVNULL

    def pre_exec():
        if nice:
            try:
                os.nice(nice)
            except OSError:
                pass

    return subprocess.Popen([sys.executable, "-m", "controller.cli", *args], env=dict(os.environ, **(env or {})),
                            cwd=REPO, preexec_fn=pre_exec,
                            stdout=out, stderr=subprocess.STDOUT if log is not None else subprocess.DEVNULL)


def stop(p: subprocess.Popen | None, sig=signal.SIGTERM, timeout: float = 10) -> int | None:
    if p is None or p.poll() is not None:
        return None if p is None else p.returncode
    p.send_signal(sig)
    try:
        return p.wait(timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.wait(5)


def tail(log: Path, n: int = 3000) -> str:
    return log.read_text(errors="replace")[-n:] if log.exists() else "(no log)"


class Observer:
    """A Zenoh client session (of ``endpoint``, or ``config``) recording ``state`` (receive time, publish time,
    dict), ``events`` and ``alive``."""

    def __init__(self, endpoint: str, system: str = "sim", keep: int = 20000, config: dict | None = None):
        self.keys = Keys(system)
        self.session = zenoh.open(zenoh.Config.from_json5(json.dumps(config or client_config(endpoint, base=None))))
        self.lock = threading.Lock()
        self.states: list[tuple[float, int, dict]] = []
        self.events: list[dict] = []
        self.alive: list[tuple[float, str]] = []
        self.keep = keep
        self.bad = 0
        self._subs = [self.session.declare_subscriber(self.keys.state, self._on_state),
                      self.session.declare_subscriber(self.keys.events, self._on_event),
                      self.session.liveliness().declare_subscriber(self.keys.alive, self._on_alive, history=True)]

    def _on_state(self, s) -> None:
        t = time.monotonic()
        try:
            pub_ns = int.from_bytes(s.attachment.to_bytes(), "little", signed=True) if s.attachment else 0
            d = json.loads(s.payload.to_bytes())
        except Exception:  # noqa: BLE001
            self.bad += 1
            return
        with self.lock:
            self.states.append((t, pub_ns, d))
            if len(self.states) > self.keep:
                del self.states[: len(self.states) - self.keep]

    def _on_event(self, s) -> None:
        with self.lock:
            try:
                self.events.append(json.loads(s.payload.to_bytes()))
            except ValueError:
                self.bad += 1

    def _on_alive(self, s) -> None:
        with self.lock:
            self.alive.append((time.monotonic(), "PUT" if s.kind == zenoh.SampleKind.PUT else "DELETE"))

    def count(self) -> int:
        with self.lock:
            return len(self.states) and self.states[-1][2]["tick"]

    def last(self) -> dict | None:
        with self.lock:
            return self.states[-1][2] if self.states else None

    def since(self, t0: float) -> list[tuple[float, int, dict]]:
        with self.lock:
            return [x for x in self.states if x[0] >= t0]

    def wait(self, pred, timeout: float, poll: float = 0.005):
        """Wait until ``pred(self)`` is truthy; returns its value (or None on timeout)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            v = pred(self)
            if v:
                return v
            time.sleep(poll)
        return None

    def wait_flowing(self, timeout: float, n: int = 25) -> bool:
        t0 = time.monotonic()
        return bool(self.wait(lambda o: len(o.since(t0)) >= n, timeout))

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self.session.close()


def start_router(endpoint: str, log: Path, config: Path | None = None) -> subprocess.Popen:
    args = ["router", "--listen", endpoint] + (["--zenoh-config", str(config)] if config else [])
    p = fovcam(*args, log=log)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and "router ready" not in tail(log):
        if p.poll() is not None:
            raise RuntimeError(f"router exited {p.returncode}: {tail(log)}")
        time.sleep(0.05)
    return p


__all__ = ["DEPLOY", "Observer", "client_config", "fovcam", "free_port", "start_router", "stop", "tail",
           "write_config"]
