"""``fovcam up``: prints the token URL, the link logs the browser in, SIGTERM stops both children."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import httpx

from tests.controller.zenoh_util import authenticated_bus
from tests.server.harness import REPO, free_port


def test_fovcam_up_prints_url_and_shuts_down_cleanly(tmp_path):
    port = free_port()
    env = dict(
        os.environ,
        FOVCAM_ZENOH_ENDPOINT=f"tcp/127.0.0.1:{free_port()}",
        FOVCAM_RUNS_DIR=str(tmp_path),
        FOVCAM_OPERATOR_TOKEN="fixed-operator-token-123456",
        PYTHONUNBUFFERED="1",
    )
    p = subprocess.Popen(
        [sys.executable, "-m", "controller.cli", "up", "--port", str(port)],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        line, deadline = "", time.monotonic() + 90
        while time.monotonic() < deadline and not line.startswith("Console: "):
            line = p.stdout.readline()
        assert line.strip() == f"Console: http://127.0.0.1:{port}/?token=fixed-operator-token-123456"
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as c:
            r = c.get("/?token=fixed-operator-token-123456", follow_redirects=True)
            assert r.status_code == 200 and "fovcam console" in r.text  # followed the redirect to /
            assert c.get("/api/v1/me").json()["role"] == "operator"  # via the cookie
            assert c.get("/?token=wrong", follow_redirects=False).headers.get("set-cookie") is None
            deadline = time.monotonic() + 20
            while not c.get("/api/v1/health").json()["controller_online"]:
                assert time.monotonic() < deadline
                time.sleep(0.2)
        children = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()
        assert len(children) == 2
        p.send_signal(signal.SIGTERM)
        assert p.wait(30) == 0
        for pid in children:
            assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split()[2] == "Z"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_controller_loss_shows_offline_and_commands_503(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with authenticated_bus(endpoint=endpoint):
        _controller_loss(endpoint, tmp_path)


def _controller_loss(endpoint, tmp_path):
    from server.settings import Settings
    from tests.server.harness import OP1, TOKENS, ConsoleServer, auth, start_controller, wait_for

    ctrl = start_controller(endpoint, tmp_path)
    try:
        s = Settings(
            port=free_port(),
            zenoh_endpoint=endpoint,
            tokens=TOKENS,
            enable_viser=False,
            command_timeout_s=0.5,
        )
        with ConsoleServer(s) as console:
            health = lambda: httpx.get(console.url + "/api/v1/health").json()  # noqa: E731
            wait_for(lambda: health()["controller_online"], 20)
            ctrl.kill()
            ctrl.wait()
            h = wait_for(lambda: (h := health()) and not h["controller_online"] and h["stale"] and h, 5)
            assert h["last_state_age_s"] > 0.5
            state = httpx.get(console.url + "/api/v1/state", headers=auth(OP1)).json()
            assert state["online"] is False and state["stale"] is True
            r = httpx.post(console.url + "/api/v1/lease", headers=auth(OP1))  # the controller holds leases
            assert r.status_code == 503 and "no reply" in r.json()["detail"]
            r = httpx.post(console.url + "/api/v1/estop", headers=auth(OP1))
            assert r.status_code == 503 and "no reply" in r.json()["detail"]
    finally:
        if ctrl.poll() is None:
            ctrl.kill()
            ctrl.wait()
