"""``fovcam up``: prints the token URL, the link logs the browser in, SIGTERM / SIGHUP stop both
children and their children; if ``fovcam up`` is SIGKILLed the kernel stops them (PDEATHSIG)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import httpx
import pytest

from tests.controller.zenoh_util import authenticated_bus
from tests.procs import alive
from tests.server.harness import REPO, free_port


def _start_up(tmp_path, record: bool = False) -> tuple[subprocess.Popen, int, str]:
    """``fovcam up`` on free ports; (process, console port, its Console line) once it printed it."""
    port = free_port()
    env = dict(
        os.environ,
        FOVCAM_ZENOH_ENDPOINT=f"tcp/127.0.0.1:{free_port()}",
        FOVCAM_RUNS_DIR=str(tmp_path),
        FOVCAM_OPERATOR_TOKEN="fixed-operator-token-123456",
        PYTHONUNBUFFERED="1",
    )
    p = subprocess.Popen(
        [sys.executable, "-m", "controller.cli", "up", "--port", str(port), "--camera", "synthetic"]
        + ([] if record else ["--priority", "none", "--record", "off"]),
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    line, deadline = "", time.monotonic() + 90
    while time.monotonic() < deadline and p.poll() is None and not line.startswith("Console: "):
        line = p.stdout.readline()
    if not line.startswith("Console: "):
        p.kill()  # its children follow (PR_SET_PDEATHSIG)
        p.wait()
        raise AssertionError(f"fovcam up printed no console URL: {line!r}")
    return p, port, line


def _group_members(pgids: set[int]) -> set[int]:
    """Live pids whose process group is one of ``pgids`` (children and grandchildren of ``fovcam up``)."""
    out = set()
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                fields = open(f"/proc/{d}/stat").read().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            if int(fields[2]) in pgids and fields[0] != "Z":
                out.add(int(d))
    return out


def _stop_all(p: subprocess.Popen, pids: set[int]) -> None:
    for pid in [p.pid, *pids]:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    p.wait(10)


def _exit_times(pids: dict[int, str], timeout_s: float) -> dict[str, float]:
    """Seconds until each of ``pids`` (pid -> name) is gone; AssertionError after ``timeout_s``."""
    t0, left, out = time.monotonic(), dict(pids), {}
    while left:
        assert time.monotonic() - t0 < timeout_s, f"still running after {timeout_s} s: {left}"
        for pid in [pid for pid in left if not alive(pid)]:
            out[left.pop(pid)] = time.monotonic() - t0
        time.sleep(0.005)
    return out


def _name(pid: int) -> str:
    argv = open(f"/proc/{pid}/cmdline").read().split("\0")
    return argv[3] if len(argv) > 3 and argv[3] in ("controller", "server") else f"pid {pid}"


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGKILL])
def test_fovcam_up_children_stop_on_hangup_and_on_its_death(tmp_path, sig):
    """SIGHUP (terminal closed): ``fovcam up`` stops both children's groups; SIGKILL: the kernel's
    PDEATHSIG stops them. Every process of both groups is gone within 1.0 s (the issue's figure;
    0.2-0.4 s measured on the idle 2-core machine), stretched by the machine's oversubscription
    (1-minute load / cores, at most 3x: other jobs share these cores)."""
    p, _, _ = _start_up(tmp_path)
    out = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout
    children = {int(x) for x in out.split()}
    members = _group_members(children)  # own sessions: group id = child pid
    try:
        assert len(children) == 2 and children <= members
        names = {pid: _name(pid) for pid in members}
        assert sorted(names[c] for c in children) == ["controller", "server"]
        load = min(3.0, max(1.0, os.getloadavg()[0] / os.cpu_count()))
        p.send_signal(sig)
        dt = _exit_times(names, 10.0)
        shown = {k: round(v, 2) for k, v in dt.items()}
        print(f"{signal.Signals(sig).name}: gone after {shown} s (load x{load:.1f})")
        assert max(dt.values()) < 1.0 * load, (dt, load)
        if sig == signal.SIGHUP:
            assert p.wait(5) == 0
    finally:
        _stop_all(p, _group_members(children))


def test_fovcam_up_prints_url_and_shuts_down_cleanly(tmp_path):
    p, port, line = _start_up(tmp_path, record=True)
    try:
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
            wait_for(lambda: (h := health())["controller_online"] and h["last_state_age_s"] is not None, 20)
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


def test_fovcam_up_refuses_a_bad_rig_before_starting_anything(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[rig]\nname = 'x'\n")
    r = subprocess.run([sys.executable, "-m", "controller.cli", "up", "--rig", str(bad), "--port", str(free_port())],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == "", (r.returncode, r.stdout)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fovcam up: --rig: ") and str(bad) in lines[0], r.stderr
