"""The router deployment's mutual TLS + ACL by certificate common name, on loopback: a router with
:func:`controller.bus.tls.router_config` and one client per role with deploy/make-certs.sh's
certificates. Only the controller's certificate publishes telemetry, holds ``alive`` and serves
``cmd/**``; only a console's queries it; a viewer reads; a twin adds ``twin/**``; a client without
a certificate of the lab CA does not get in."""

from __future__ import annotations

import json
import os
import subprocess
import time

import pytest
import zenoh

from controller.bus.tls import client_config, router_config
from tests.controller.zenoh_util import free_port
from tests.server.harness import REPO

STATE, CMD, ALIVE, TWIN = "fovcam/sim/state", "fovcam/sim/cmd/estop", "fovcam/sim/alive", "fovcam/sim/twin/pose"


def make_certs(d, env=None):
    subprocess.run(["sh", str(REPO / "deploy" / "make-certs.sh"), "127.0.0.1"], check=True, capture_output=True,
                   env={**os.environ, "CERTS_DIR": str(d), **(env or {})})
    return d


def opened(cfg: dict) -> zenoh.Session:
    return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))


def wait(pred, timeout=5.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def replies(s, key, timeout=1.0) -> list[bytes]:
    return [r.ok.payload.to_bytes() for r in s.get(key, timeout=timeout) if r.ok is not None]


@pytest.fixture(scope="module")
def net(tmp_path_factory):
    """(certs dir, endpoint, open(role) -> client session, sessions list to close)."""
    certs = make_certs(tmp_path_factory.mktemp("certs"))
    ep = f"tls/127.0.0.1:{free_port()}"
    router = opened(router_config([ep], certs))
    sessions = []

    def client(role, cert=None, where=certs):
        s = opened(client_config(role, [ep], where, cert))
        sessions.append(s)
        return s

    yield certs, ep, client
    for s in sessions:
        s.close()
    router.close()


@pytest.fixture(scope="module")
def controller(net):
    """A controller-certificate session: ``alive``, a ``cmd/**`` queryable, state published; what it
    received (queries, twin puts)."""
    _, _, client = net
    s = client("controller")
    seen = {"queries": [], "twin": [], "state": []}

    def on_query(q):
        seen["queries"].append(str(q.key_expr))
        q.reply(q.key_expr, b"controller")

    keep = [s.liveliness().declare_token(ALIVE), s.declare_queryable("fovcam/sim/cmd/**", on_query),
            s.declare_subscriber(TWIN, lambda m: seen["twin"].append(m.payload.to_bytes())),
            s.declare_subscriber(STATE, lambda m: seen["state"].append(m.payload.to_bytes()))]
    pub = s.declare_publisher(STATE)
    return s, pub, seen, keep


def test_console_commands_and_reads(net, controller):
    _, _, client = net
    _, pub, seen, _ = controller
    c = client("console")
    got = []
    c.declare_subscriber(STATE, lambda m: got.append(m.payload.to_bytes()))
    assert wait(lambda: (pub.put(b"real"), got)[1], 5)
    assert wait(lambda: replies(c, CMD) == [b"controller"], 5)
    assert [str(r.ok.key_expr) for r in c.liveliness().get(ALIVE, timeout=1.0) if r.ok] == [ALIVE]


def test_viewer_reads_but_cannot_command_publish_or_serve(net, controller):
    _, _, client = net
    _, pub, seen, _ = controller
    v, c = client("viewer"), client("console")
    got_v, got_c = [], []
    v.declare_subscriber(STATE, lambda m: got_v.append(m.payload.to_bytes()))
    c.declare_subscriber(STATE, lambda m: got_c.append(m.payload.to_bytes()))
    assert wait(lambda: (pub.put(b"real"), got_v and got_c)[1], 5)  # the viewer reads telemetry
    n = len(seen["queries"])
    assert replies(v, CMD, 1.0) == [] and len(seen["queries"]) == n  # its cmd query never reaches the controller
    forged = v.declare_queryable("fovcam/sim/cmd/**", lambda q: q.reply(q.key_expr, b"forged"))
    fake_alive = v.liveliness().declare_token("fovcam/sim/alive")
    for _ in range(20):
        v.put(STATE, b"FAKE")
        time.sleep(0.01)
    time.sleep(0.3)
    assert b"FAKE" not in got_c and b"FAKE" not in seen["state"]  # its telemetry reaches nobody
    assert replies(c, CMD, 1.0) == [b"controller"]  # its queryable is never asked
    assert len([r for r in c.liveliness().get(ALIVE, timeout=1.0) if r.ok]) == 1  # only the controller's
    forged.undeclare()
    fake_alive.undeclare()


def test_twin_publishes_only_its_own_keys(net, controller):
    _, _, client = net
    _, _, seen, _ = controller
    t = client("twin")
    assert wait(lambda: (t.put(TWIN, b"pose"), seen["twin"])[1], 5)
    for _ in range(20):
        t.put(STATE, b"TWIN-FAKE")
        time.sleep(0.01)
    time.sleep(0.3)
    assert b"TWIN-FAKE" not in seen["state"]
    assert replies(t, CMD, 1.0) == []


def test_without_a_lab_certificate_nothing_gets_in(net, controller, tmp_path):
    certs, ep, _ = net
    _, pub, seen, _ = controller
    other = make_certs(tmp_path / "other")  # a CA of its own, same common names
    cfg = client_config("console", [ep], other)
    cfg["connect"].update(timeout_ms=2000, exit_on_failure=True)
    with pytest.raises(zenoh.ZError):
        opened(cfg)
    cfg = client_config("console", [ep], certs)
    del cfg["transport"]["link"]["tls"]["connect_certificate"], cfg["transport"]["link"]["tls"]["connect_private_key"]
    cfg["connect"].update(timeout_ms=2000, exit_on_failure=True)
    with pytest.raises(zenoh.ZError):  # no client certificate at all
        opened(cfg)
    plain = {"mode": "client", "connect": {"endpoints": [ep.replace("tls/", "tcp/")], "timeout_ms": 2000,
                                           "exit_on_failure": True}}
    with pytest.raises(zenoh.ZError):  # the TLS port speaks no plain TCP
        opened(plain)


def test_config_refuses_plain_endpoints(tmp_path):
    with pytest.raises(ValueError, match="listen: .*tcp/127.0.0.1:7447"):
        router_config(["tcp/127.0.0.1:7447"], tmp_path)
    with pytest.raises(ValueError, match="role: 'admin'"):
        client_config("admin", ["tls/127.0.0.1:7448"], tmp_path)
