"""Run what compose.yaml runs, as plain processes on loopback: router (router.json5: mutual TLS, ACL by
certificate common name) + controller (robot-pc.json5), with deploy/make-certs.sh's certificates."""

from __future__ import annotations

import json
import subprocess
import sys

import json5
import pytest
import yaml

from controller.bus.session import request
from controller.bus.tls import client_config
from controller.runtime.commands import payload
from tests.deploy.procs import DEPLOY, Observer, fovcam, free_port, start_router, stop, tail, write_config
from tests.deploy.test_router_acl import make_certs

CERTS_IN_CONTAINER = "/etc/fovcam/certs"


def _moved(cfg: dict, certs, endpoints: list[str], key: str) -> dict:
    """``cfg`` with its certificate paths in ``certs`` and its ``key`` endpoints replaced."""
    cfg = json.loads(json.dumps(cfg).replace(CERTS_IN_CONTAINER, str(certs)))
    cfg[key]["endpoints"] = endpoints
    return cfg


@pytest.mark.slow
def test_compose_commands_as_processes(tmp_path):
    compose = yaml.safe_load((DEPLOY / "compose.yaml").read_text())
    certs = make_certs(tmp_path / "certs")
    ep = f"tls/127.0.0.1:{free_port()}"
    # zenohd -> `fovcam router` with router.json5 (same mTLS + ACL), listener moved to a free loopback port
    rcfg = _moved(json5.loads((DEPLOY / "zenoh" / "router.json5").read_text()), certs, [ep], "listen")
    router = start_router(ep, tmp_path / "router.log", write_config(rcfg, tmp_path / "router.json5"))
    cmd = list(compose["services"]["controller"]["command"])
    ccfg = _moved(json5.loads((DEPLOY / "zenoh" / "robot-pc.json5").read_text()), certs, [ep], "connect")
    cfg = write_config(ccfg, tmp_path / "robot-pc.json5")
    cmd[cmd.index("--zenoh-config") + 1] = str(cfg)
    ctrl = fovcam(*cmd, "--record", "off", log=tmp_path / "controller.log")
    viewer = Observer(ep, config=client_config("viewer", [ep], certs))
    console = Observer(ep, config=client_config("console", [ep], certs))
    try:
        assert viewer.wait_flowing(60), tail(tmp_path / "controller.log")
        st = viewer.last()
        assert st["schema"] == "fovcam.state" and len(st["q"]) == 16
        hc = compose["services"]["controller"]["healthcheck"]["test"][1:]
        hc[hc.index("--zenoh-config") + 1] = str(cfg)
        r = subprocess.run([sys.executable, "-m", "controller.cli", *hc[1:]], capture_output=True, text=True,
                           timeout=30)
        assert r.returncode == 0 and r.stdout.startswith("healthy"), (r.stdout, r.stderr)
        # ACL: the viewer certificate's command query is dropped at the router, a console's is answered
        rep = request(viewer.session, viewer.keys.cmd("estop"), payload("estop"), timeout_s=1.0)
        assert not rep.accepted and "no reply" in rep.reason, rep
        assert viewer.wait_flowing(5) and viewer.last()["estop"] is False
        rep = request(console.session, console.keys.cmd("estop"), payload("estop"), timeout_s=5.0)
        assert rep.accepted, rep
        assert viewer.wait(lambda o: o.last()["estop"] is True, 5)
    finally:
        viewer.close()
        console.close()
        rc = stop(ctrl)
        stop(router)
    assert rc == 0, tail(tmp_path / "controller.log")
    r = subprocess.run([sys.executable, "-m", "controller.cli", "health", "--zenoh-config", str(cfg),
                        "--timeout", "0.5"], capture_output=True, text=True, timeout=30)
    assert r.returncode in (1, 2), r.stdout
    assert json.loads(cfg.read_text())["mode"] == "client"
