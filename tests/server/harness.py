"""Test harness: a real ``fovcam controller --sim`` subprocess and the console on a real uvicorn
(in a thread of the test process), both on 127.0.0.1 free ports; Zenoh peers with multicast and
gossip scouting off and explicit endpoints."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
TOKENS = {
    "op-token-aaaaaaaaaaaaaaaa": ("operator", "alice"),
    "op-token-bbbbbbbbbbbbbbbb": ("operator", "bob"),
    "viewer-token-cccccccccccccc": ("viewer", "vera"),
    "admin-token-dddddddddddddd": ("admin", "root"),
}
OP1, OP2, VIEWER, ADMIN = list(TOKENS)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def auth(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


def start_controller(endpoint: str, runs_dir: Path, extra: tuple[str, ...] = ()) -> subprocess.Popen:
    env = dict(os.environ, FOVCAM_RUNS_DIR=str(runs_dir), PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "controller.cli", "controller", "--sim", "--endpoint", endpoint, *extra],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


def stop_process(p: subprocess.Popen, timeout_s: float = 10.0) -> None:
    if p.poll() is None:
        p.send_signal(2)
        try:
            p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


class ConsoleServer:
    """uvicorn serving ``create_app(settings, bridge=bridge)`` on a background thread, configured as
    ``fovcam server`` runs it (:func:`server.serve.config`)."""

    def __init__(self, settings, bridge=None):
        import uvicorn

        from server import serve
        from server.main import create_app

        self.app = create_app(settings, bridge=bridge)
        self.url = f"http://127.0.0.1:{settings.port}"
        self.server = uvicorn.Server(serve.config(self.app, settings, host="127.0.0.1"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/api/v1/health", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise RuntimeError("console did not start")

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(15)


def wait_for(pred, timeout_s: float = 10.0, every_s: float = 0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(every_s)
    raise AssertionError(f"condition not met within {timeout_s} s")


class FakeBridge:
    """A bus stand-in for light console tests: every command is accepted and recorded in ``sent``;
    ``cmd/lease`` is answered as the controller's lease would (one holder, no expiry)."""

    server_id = "console-test"

    def __init__(self):
        self.sent: list[tuple[str, dict]] = []
        self.lease_state: dict = {"holder": None}

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def command(self, name: str, payload: dict, sender: dict | None = None):
        from controller.bus.messages import Reply

        payload = payload if sender is None else {**payload, "sender": sender}
        self.sent.append((name, payload))
        if name == "lease":
            sender = payload.get("sender") or {}
            holder = {"server": sender.get("server"), "operator": sender.get("operator")}
            self.lease_state = {"holder": holder if payload.get("action") in ("acquire", "renew") else None}
            return Reply(True, "lease", dict(self.lease_state))
        return Reply(True, "")


def light_console(**kw) -> ConsoleServer:
    """A console on a free port with no controller and no 3D view (``kw`` → Settings)."""
    from server.settings import Settings

    s = Settings(**{"port": free_port(), "tokens": TOKENS, "enable_viser": False, **kw})
    return ConsoleServer(s, bridge=FakeBridge())


@contextmanager
def console_page(url: str, token: str, viewport: dict | None = None):
    """A page of Debian's Chromium (:func:`tests.server.test_browser.launch`) holding ``token``'s session
    cookie for the console at ``url``; yields ``(page, errors)``, ``errors`` collecting the page's uncaught
    exceptions. The browser closes after."""
    from playwright.sync_api import sync_playwright

    from tests.server.test_browser import launch

    with sync_playwright() as pw:
        browser = launch(pw)
        try:
            page = browser.new_page(viewport=viewport) if viewport else browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            assert page.request.post(url + "/api/v1/login", data={"token": token}).ok  # the session cookie
            yield page, errors
        finally:
            browser.close()
