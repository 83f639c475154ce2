"""Run what compose.yaml runs, as plain processes on loopback: router (router.json5's ACL) + controller."""

from __future__ import annotations

import json
import subprocess
import sys

import json5
import pytest
import yaml

from controller.bus.session import request
from controller.runtime.commands import payload
from tests.deploy.procs import (
    DEPLOY,
    Observer,
    client_config,
    fovcam,
    free_port,
    start_router,
    stop,
    tail,
    write_config,
)


@pytest.mark.slow
def test_compose_commands_as_processes(tmp_path):
    compose = yaml.safe_load((DEPLOY / "compose.yaml").read_text())
    ep = f"tcp/127.0.0.1:{free_port()}"
    # zenohd -> `fovcam router` with router.json5: same ACL, listeners moved to a free loopback port, no TLS
    rcfg = json5.loads((DEPLOY / "zenoh" / "router.json5").read_text())
    rcfg["listen"]["endpoints"] = [ep]
    rcfg["transport"]["link"].pop("tls")
    router = start_router(ep, tmp_path / "router.log", write_config(rcfg, tmp_path / "router.json5"))
    cmd = list(compose["services"]["controller"]["command"])
    cfg = write_config(client_config(ep), tmp_path / "robot-pc.json5")  # robot-pc.json5 -> this port
    cmd[cmd.index("--zenoh-config") + 1] = str(cfg)
    ctrl = fovcam(*cmd, "--record", "off", log=tmp_path / "controller.log")
    obs = Observer(ep)
    try:
        assert obs.wait_flowing(60), tail(tmp_path / "controller.log")
        st = obs.last()
        assert st["schema"] == "fovcam.state" and len(st["q"]) == 16
        hc = compose["services"]["controller"]["healthcheck"]["test"][1:]
        hc[hc.index("--zenoh-config") + 1] = str(cfg)
        r = subprocess.run([sys.executable, "-m", "controller.cli", *hc[1:]], capture_output=True, text=True,
                           timeout=30)
        assert r.returncode == 0 and r.stdout.startswith("healthy"), (r.stdout, r.stderr)
        # ACL: this observer is a loopback tcp client, not a console -> its command query is dropped
        rep = request(obs.session, obs.keys.cmd("estop"), payload("estop"), timeout_s=1.0)
        assert not rep.accepted and "no reply" in rep.reason, rep
        assert obs.wait_flowing(5) and obs.last()["estop"] is False
    finally:
        obs.close()
        rc = stop(ctrl)
        stop(router)
    assert rc == 0, tail(tmp_path / "controller.log")
    r = subprocess.run([sys.executable, "-m", "controller.cli", "health", "--endpoint", ep, "--timeout", "0.5"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode in (1, 2), r.stdout
    assert json.loads(cfg.read_text())["mode"] == "client"
