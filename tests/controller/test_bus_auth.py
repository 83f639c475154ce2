"""The authenticated bus (controller.bus.auth) and the controller's lease (controller.runtime.lease):
secrets files, who may connect, the ACL by role, and the lease rules; an in-process loop (stub core)
on a real authenticated Zenoh session over loopback."""

from __future__ import annotations

import json
import os
import stat
import time

import pytest

from controller.bus import auth
from controller.bus.fields import ValidationError
from controller.bus.keys import Keys
from controller.bus.session import open_session, request
from controller.runtime.commands import payload
from controller.runtime.lease import ControllerLease
from tests.controller.zenoh_util import bus, endpoint, raw_session, stub_controller, take_lease  # noqa: F401 (fixtures)
from tests.server.harness import wait_for

KEYS = Keys("sim")


# ---------------------------------------------------------------- secrets files
def test_secrets_are_private_and_random(tmp_path):
    a = auth.create_secrets("sim", tmp_path / "a")
    b = auth.create_secrets("sim", tmp_path / "b")
    for p in (a.path, a.dictionary_file):
        assert stat.S_IMODE(p.stat().st_mode) == 0o600
    assert stat.S_IMODE(a.directory.stat().st_mode) == 0o700
    assert a.endpoint == f"unixsock-stream/{a.directory / 'bus.sock'}"
    assert set(a.passwords) == set(auth.ROLES) and len(set(a.passwords.values())) == 5
    assert not set(a.passwords.values()) & set(b.passwords.values())
    lines = a.dictionary_file.read_text().split()
    assert sorted(x.split(":")[0] for x in lines) == ["console", "robot", "twin", "viewer"]  # nobody may log in as controller
    assert auth.load_secrets(a.path) == a


def test_secrets_open_to_others_are_refused(tmp_path):
    s = auth.create_secrets("sim", tmp_path / "s")
    os.chmod(s.path, 0o640)
    with pytest.raises(auth.BusAuthError, match="mode 640"):
        auth.load_secrets(s.path)
    os.chmod(s.path, 0o600)
    os.chmod(s.directory, 0o755)
    with pytest.raises(auth.BusAuthError, match="mode 755"):
        auth.load_secrets(s.path)


def test_a_file_from_before_the_robot_role_still_loads_and_the_robot_cannot_join(tmp_path):
    s = auth.create_secrets("sim", tmp_path / "old")
    d = json.loads(s.path.read_text())
    del d["passwords"]["robot"]  # what fovcam wrote before the robot role existed
    s.path.write_text(json.dumps(d))
    old = auth.load_secrets(s.path)
    assert auth.credentials(old, "console")["user"] == "console"
    with pytest.raises(auth.BusAuthError, match="no password for role 'robot'"):
        auth.credentials(old, "robot")
    d["passwords"]["viewer"] = "short"
    s.path.write_text(json.dumps(d))
    with pytest.raises(auth.BusAuthError, match=">= 16 characters"):
        auth.load_secrets(s.path)


def test_bus_config_cli_prints_a_role_config(tmp_path, capsys):
    from controller.cli import main

    s = auth.create_secrets("sim", tmp_path / "s")
    assert main(["bus", "config", "--role", "viewer", "--secrets", str(s.path)]) == 0
    cfg = json.loads(capsys.readouterr().out)
    assert cfg["connect"]["endpoints"] == [s.endpoint] and cfg["listen"]["endpoints"] == []
    assert cfg["transport"]["auth"]["usrpwd"] == {"user": "viewer", "password": s.passwords["viewer"]}
    assert "access_control" not in cfg and s.passwords["controller"] not in json.dumps(cfg)
    assert main(["bus", "config", "--role", "controller", "--secrets", str(s.path), "--endpoint", "tcp/127.0.0.1:1"]) == 0
    cfg = json.loads(capsys.readouterr().out)
    assert cfg["listen"]["endpoints"] == ["tcp/127.0.0.1:1"] and cfg["access_control"]["default_permission"] == "deny"
    import zenoh

    zenoh.Config.from_json5(json.dumps(cfg))  # Zenoh accepts it


# ---------------------------------------------------------------- lease rules (no bus)
class Clock:
    t = 0.0

    def __call__(self):
        return self.t


def lease_cmd(action, who, token, force=False):
    return payload("lease", action=action, force=force, sender={"server": "s1", "operator": who, "lease": token})


def test_lease_rules():
    clock = Clock()
    lease = ControllerLease(ttl_s=10.0, clock=clock)
    a, b = "a" * 20, "b" * 20
    assert lease.handle(lease_cmd("acquire", "alice", a)).accepted
    with pytest.raises(ValidationError, match="held by alice@s1"):
        lease.handle(lease_cmd("acquire", "bob", b))
    with pytest.raises(ValidationError, match="held by alice@s1"):
        lease.check("start", {"operator": "bob", "lease": b})
    with pytest.raises(ValidationError, match="held by alice@s1"):
        lease.check("start", None)
    lease.check("estop", None)  # never refused
    lease.check("start", {"lease": a})
    clock.t = 9.0
    assert lease.handle(lease_cmd("renew", "alice", a)).accepted
    clock.t = 18.5
    assert lease.info()["holder"]["operator"] == "alice"  # renewed at 9 s
    clock.t = 19.5
    assert lease.info()["holder"] is None  # lapsed
    with pytest.raises(ValidationError, match="not held"):
        lease.handle(lease_cmd("renew", "alice", a))
    assert lease.handle(lease_cmd("acquire", "bob", b)).accepted
    assert lease.handle(lease_cmd("acquire", "root", "r" * 20, force=True)).accepted  # broken by force
    assert lease.handle(lease_cmd("release", "root", "r" * 20)).accepted and lease.info()["holder"] is None
    with pytest.raises(ValidationError, match="sender.lease"):
        lease.handle(payload("lease", action="acquire", sender={"operator": "x", "lease": "short"}))


# ---------------------------------------------------------------- the loop on an authenticated bus
@pytest.fixture
def controller(bus, endpoint, tmp_path):
    with stub_controller(endpoint, tmp_path) as loop:
        yield loop


@pytest.mark.parametrize("who", ["none", "wrong-password", "controller-name"])
def test_no_credentials_no_bus(controller, bus, endpoint, who):
    role, pw = {"none": (None, None), "wrong-password": ("console", "x" * 32),
                "controller-name": ("controller", bus.passwords["controller"])}[who]
    s = raw_session(endpoint, role, pw)
    try:
        got = []
        s.declare_subscriber(KEYS.state, lambda smp: got.append(1))
        time.sleep(0.5)
        assert list(s.info.peers_zid()) == []  # the handshake failed
        r = request(s, KEYS.cmd("estop"), payload("estop"), timeout_s=0.5)
        assert not r.accepted and r.reason.startswith("no reply")
        assert got == [] and not controller.supervisor.estop
    finally:
        s.close()


def test_roles_on_the_controllers_acl(controller, bus, endpoint):
    console = open_session(listen=False, endpoint=endpoint, role="console")
    viewer = open_session(listen=False, endpoint=endpoint, role="viewer")
    try:
        seen = {"console": 0, "viewer": 0}
        console.declare_subscriber(KEYS.state, lambda smp: seen.__setitem__("console", seen["console"] + 1))
        viewer.declare_subscriber(KEYS.state, lambda smp: seen.__setitem__("viewer", seen["viewer"] + 1))
        wait_for(lambda: seen["console"] > 5 and seen["viewer"] > 5, 5)  # both read telemetry
        r = request(viewer, KEYS.cmd("estop"), payload("estop"), timeout_s=0.5)
        assert not r.accepted and r.reason.startswith("no reply")  # a viewer's query never arrives
        assert not controller.supervisor.estop
        r = request(console, KEYS.cmd("start"), payload("start"), timeout_s=2)
        assert not r.accepted and r.reason.startswith("lease: not held")  # commands need the lease
        me = take_lease(console)
        r = request(console, KEYS.cmd("mode"), payload("mode", mode="kinematic", sender=me), timeout_s=2)
        assert r.accepted, r
        assert request(console, KEYS.cmd("estop"), payload("estop"), timeout_s=2).accepted
        assert controller.supervisor.estop
    finally:
        viewer.close()
        console.close()
