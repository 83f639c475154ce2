"""Session helpers: endpoint override, config files (client mode), JSON queryable replies."""

import json
import os
import subprocess
import sys
import time

import pytest
import zenoh

from controller.bus.fields import ValidationError
from controller.bus.messages import Reply
from controller.bus.session import (
    config_from_file,
    declare_json_queryable,
    default_endpoint,
    make_config,
    request,
)
from tests.controller.zenoh_util import endpoint, free_port, zenoh_pair  # noqa: F401 (fixtures)


def test_endpoint_env(monkeypatch):
    monkeypatch.delenv("FOVCAM_ZENOH_ENDPOINT", raising=False)
    assert default_endpoint() == "tcp/127.0.0.1:7447"
    monkeypatch.setenv("FOVCAM_ZENOH_ENDPOINT", "tcp/127.0.0.1:9999")
    assert default_endpoint() == "tcp/127.0.0.1:9999"


def test_config_file_defaults_to_client(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('{ connect: { endpoints: ["tcp/127.0.0.1:1"] } }')
    assert json.loads(config_from_file(f).get_json("mode")) == "client"
    f.write_text('{ "mode": "peer" }')
    assert json.loads(config_from_file(f).get_json("mode")) == "peer"
    cfg = make_config("peer", listen=["tcp/127.0.0.1:1"])
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("scouting/gossip/enabled")) is False


def test_queryable_always_replies(zenoh_pair):
    a, b = zenoh_pair

    def handler(key, payload):
        if payload == b"boom":
            raise RuntimeError("kaput")
        if payload == b"bad":
            raise ValidationError("x", "must be < 1")
        return Reply(True, key)

    q = declare_json_queryable(a, "t/cmd/**", handler)
    time.sleep(0.2)
    assert request(b, "t/cmd/go", b"ok", timeout_s=5) == Reply(True, "t/cmd/go")
    assert request(b, "t/cmd/go", b"bad", timeout_s=5) == Reply(False, "x: must be < 1")
    r = request(b, "t/cmd/go", b"boom", timeout_s=5)
    assert not r.accepted and "kaput" in r.reason
    q.undeclare()
    r = request(b, "t/cmd/go", b"ok", timeout_s=0.3)
    assert not r.accepted and "no reply" in r.reason


@pytest.mark.slow
def test_controller_as_client_of_a_router(tmp_path):
    """``--zenoh-config``: controller and observer are both clients of a (Python) router."""
    port = free_port()
    router = zenoh.open(make_config("router", listen=[f"tcp/127.0.0.1:{port}"]))
    cfg = tmp_path / "client.json5"
    cfg.write_text(json.dumps({"connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
                               "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}))
    env = dict(os.environ, FOVCAM_RUNS_DIR=str(tmp_path))
    p = subprocess.Popen([sys.executable, "-m", "controller.cli", "controller", "--sim", "--system", "rig2",
                          "--zenoh-config", str(cfg), "--duration", "20", "--record", "off"], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    obs = zenoh.open(make_config("client", connect=[f"tcp/127.0.0.1:{port}"]))
    got = []
    sub = obs.declare_subscriber("fovcam/rig2/state", lambda s: got.append(1))
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and len(got) < 100:
            time.sleep(0.05)
        assert len(got) >= 100
        assert request(obs, "fovcam/rig2/cmd/estop", {"schema": "fovcam.cmd.estop", "version": 1}).accepted
    finally:
        p.terminate()
        p.wait(timeout=10)
        sub.undeclare()
        obs.close()
        router.close()
