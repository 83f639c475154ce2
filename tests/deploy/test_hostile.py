"""Hostile processes on loopback against an authenticated bus (issue 16): a controller (in-process
loop, stub core) on an authenticated TCP endpoint, consoles (real uvicorn + bridge, in threads),
and attackers as plain Zenoh sessions, sessions with a role's credentials, and squatters.

What reaches an operator is what the console's bridge writes into its store and frame hub: the
tests record every write there, from before the bridge opens.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time

import httpx
import pytest
import zenoh

from controller.bus.keys import Keys
from controller.bus.messages import Reply
from controller.bus.session import request
from controller.runtime.commands import payload
from tests.controller.zenoh_util import authenticated_bus, free_port, raw_session, stub_controller
from tests.server.harness import ADMIN, OP1, OP2, TOKENS, ConsoleServer, auth, wait_for

KEYS = Keys("sim")
FAKE = b'{"fake": "by a hostile process"}'
FAKE_EVENT = json.dumps({"seq": 10**9, "t": 0.0, "level": "info", "kind": "hostile", "message": "forged"}).encode()


class Recorder:
    """Every payload the console's bridge stores (state/tip/params/events/camera) and its replies."""

    def __init__(self, app):
        self.lock = threading.Lock()
        self.stored: list[tuple[str, bytes]] = []
        store, frames = app.state.store, app.state.frames
        put, put_event, publish = store.put, store.put_event, frames.publish

        def rec(kind, raw):
            with self.lock:
                self.stored.append((kind, bytes(raw)))

        store.put = lambda key, raw: (rec(key, raw), put(key, raw))[1]
        store.put_event = lambda raw: (rec("events", raw), put_event(raw))[1]
        frames.publish = lambda jpeg, att: (rec("camera", jpeg), publish(jpeg, att))[1]

    def forged(self) -> list:
        with self.lock:
            return [(k, r) for k, r in self.stored if b"hostile" in r or r == FAKE]

    def count(self, kind: str) -> int:
        with self.lock:
            return sum(1 for k, _ in self.stored if k == kind)


@contextlib.contextmanager
def console(endpoint: str, **kw):
    """A console server on the authenticated bus; yields (ConsoleServer, Recorder)."""
    from server.settings import Settings

    s = Settings(port=free_port(), zenoh_endpoint=endpoint, tokens=TOKENS, enable_viser=False,
                 command_timeout_s=kw.pop("command_timeout_s", 1.0), **kw)
    c = ConsoleServer(s)
    rec = Recorder(c.app)
    with c:
        yield c, rec


def post(c, path, token=OP1):
    return httpx.post(c.url + "/api/v1" + path, headers=auth(token), timeout=10)


def health(c):
    return httpx.get(c.url + "/api/v1/health", timeout=5).json()


@pytest.fixture
def rig(tmp_path):
    """(endpoint, secrets, controller loop, console, recorder): everything authenticated and flowing."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with authenticated_bus(endpoint=endpoint) as sec, stub_controller(endpoint, tmp_path) as loop, \
            console(endpoint) as (c, rec):
        wait_for(lambda: health(c)["controller_online"] and rec.count("state") > 10, 20)
        yield endpoint, sec, loop, c, rec


def attack(s, stop: threading.Event, jpeg: bytes = b"\xff\xd8hostile") -> threading.Thread:
    """Publish fake state/tip/params/events/camera on ``s`` until ``stop`` or until ``s`` closes."""
    def run():
        try:
            while not stop.is_set():
                for key in (KEYS.state, KEYS.tip, KEYS.params):
                    s.put(key, FAKE)
                s.put(KEYS.events, FAKE_EVENT)
                s.put(KEYS.camera_jpeg, jpeg)
                time.sleep(0.01)
        except zenoh.ZError:  # the session was closed under the attacker: its attack is over
            return

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def forge_controller(s):
    """Declare ``alive`` and a ``cmd/**`` queryable that accepts everything with reason 'forged'."""
    def on_query(q):
        q.reply(q.key_expr, Reply(True, "forged by hostile").to_json())

    return [s.liveliness().declare_token(KEYS.alive), s.declare_queryable(KEYS.cmd_all, on_query)]


# ---------------------------------------------------------------- attackers on a live controller
@pytest.mark.parametrize("creds", ["none", "wrong-password", "viewer", "twin", "console"])
def test_hostile_session_gets_no_command_and_nothing_into_the_console(rig, creds):
    """No credentials / a wrong password cannot connect; a viewer/twin/console credential holder
    cannot publish telemetry, hold ``alive`` or serve ``cmd/**`` (the controller's ACL drops it),
    and only a console may query: and then still needs the lease."""
    endpoint, sec, loop, c, rec = rig
    user, pw = {"none": (None, None), "wrong-password": ("console", "w" * 32)}.get(creds, (creds, None))
    s = raw_session(endpoint, user, pw or (sec.passwords[user] if user else None))
    stop = threading.Event()
    try:
        replies = [request(s, KEYS.cmd(n), payload(n, **f), timeout_s=0.5)
                   for n, f in (("estop", {}), ("mode", {"mode": "kinematic"}), ("start", {}))]
        decls = forge_controller(s)
        t = attack(s, stop)
        if creds == "console":  # may query: e-stop accepted, the rest refused for want of the lease
            assert replies[0].accepted and "forged" not in replies[0].reason
            assert all(not r.accepted and r.reason.startswith("lease:") for r in replies[1:]), replies
            assert post(c, "/estop/reset", ADMIN).status_code == 409  # (the console itself needs the lease)
        else:
            assert not any(r.accepted for r in replies), replies
            assert not loop.supervisor.estop
        time.sleep(0.5)
        n0 = rec.count("state")
        time.sleep(0.3)
        assert rec.count("state") > n0  # the real controller's state still flows
        assert rec.forged() == []  # nothing of the attacker's reached the console
        r = post(c, "/estop")
        assert r.status_code == 200 and "forged" not in r.json()["reason"]  # answered by the controller
        assert loop.supervisor.estop
        stop.set()
        t.join(2)
        for d in decls:
            d.undeclare()
    finally:
        stop.set()
        s.close()


def test_forged_cmd_reply_is_never_shown(rig):
    """A credential holder serving ``cmd/**`` with forged 'accepted' replies: the console's
    replies are the controller's (a viewer's queryable is not even declared to consoles)."""
    endpoint, sec, loop, c, rec = rig
    forgers = [raw_session(endpoint, r, sec.passwords[r]) for r in ("viewer", "console", "twin")]
    try:
        decls = [d for s in forgers for d in forge_controller(s)]
        time.sleep(0.5)
        assert post(c, "/lease").status_code == 200
        for path in ("/mode", "/estop", "/estop/reset"):
            r = httpx.post(c.url + "/api/v1" + path, headers=auth(OP1), json={"mode": "kinematic"}, timeout=10)
            assert r.status_code == 200 and "forged" not in r.text, (path, r.text)
        for d in decls:
            d.undeclare()
    finally:
        for s in forgers:
            s.close()


# ---------------------------------------------------------------- squatters
@pytest.mark.parametrize("squatter", ["plain", "own-dictionary", "viewer-password"])
def test_squatter_after_the_controller_dies_is_not_believed(tmp_path, squatter):
    """The controller dies; a process listens on its endpoint, holds ``alive``, serves ``cmd/**``
    and publishes state. Without the console's password in its dictionary the console cannot join
    it: the console shows the controller offline, and the operator's e-stop is 503, never accepted."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with authenticated_bus(endpoint=endpoint) as sec, console(endpoint) as (c, rec):
        with stub_controller(endpoint, tmp_path):
            wait_for(lambda: health(c)["controller_online"] and rec.count("state") > 10, 20)
        wait_for(lambda: not health(c)["controller_online"], 5)
        d = tmp_path / "sq"
        d.mkdir(mode=0o700)
        (d / "dict").write_text(f"console:guess\nviewer:{sec.passwords['viewer']}\n")
        user, pw, dic = {"plain": (None, None, None), "own-dictionary": ("controller", "x" * 20, d / "dict"),
                         "viewer-password": ("viewer", sec.passwords["viewer"], d / "dict")}[squatter]
        sq = raw_session(endpoint, user, pw, listen=True, dictionary_file=dic)
        stop = threading.Event()
        try:
            decls = forge_controller(sq)
            t = attack(sq, stop)
            time.sleep(2.0)  # the console retries its connection meanwhile
            h = health(c)
            assert not h["controller_online"]
            r = post(c, "/estop")
            assert r.status_code == 503 and "forged" not in r.text, r.text
            assert rec.forged() == []
            stop.set()
            t.join(2)
            for x in decls:
                x.undeclare()
        finally:
            stop.set()
            sq.close()


# ---------------------------------------------------------------- two consoles, one lease
def test_two_consoles_share_the_controllers_one_lease(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with authenticated_bus(endpoint=endpoint), stub_controller(endpoint, tmp_path) as loop, \
            console(endpoint) as (a, _), console(endpoint) as (b, _):
        for c in (a, b):
            wait_for(lambda c=c: health(c)["controller_online"], 20)
        assert post(a, "/lease", OP1).status_code == 200  # alice on A
        holder = loop.lease_gate.lease.info()["holder"]
        assert holder["operator"] == "alice" and holder["server"] == a.app.state.bridge.server_id
        r = post(b, "/lease", OP2)  # bob on B
        assert r.status_code == 409 and f"alice@{a.app.state.bridge.server_id}" in r.json()["detail"]
        r = post(b, "/motion/resume", OP2)  # B's motion command while A holds the lease
        assert r.status_code == 409 and "alice@" in r.json()["detail"]
        # even with B's own sender on the bus, the controller refuses, naming the holder
        bb = b.app.state.bridge
        rep = bb.command("start", payload("start"), b.app.state.lease.sender(None))
        assert not rep.accepted and rep.reason.startswith("lease: held by alice@")
        me = wait_for(lambda: httpx.get(b.url + "/api/v1/me", headers=auth(OP2)).json(), 5)
        wait_for(lambda: (httpx.get(b.url + "/api/v1/me", headers=auth(OP2)).json()["lease"]["holder"] or "")
                 .startswith("alice@"), 5)
        assert me["name"] == "bob"
        assert post(b, "/estop", OP2).status_code == 200 and loop.supervisor.estop  # e-stop: anyone, always
        assert post(b, "/estop/reset", OP2).status_code == 409  # reset needs the lease
        assert post(a, "/estop/reset", OP1).status_code == 200
        assert httpx.delete(a.url + "/api/v1/lease", headers=auth(OP1)).status_code == 200
        assert post(b, "/lease", OP2).status_code == 200  # free again: bob takes it
        assert loop.lease_gate.lease.info()["holder"]["operator"] == "bob"
        assert post(a, "/estop/reset", OP1).status_code == 409


# ---------------------------------------------------------------- the e-stop in every state
@pytest.mark.parametrize("state", ["no-lease", "other-console-holds", "latched", "attacked", "forged-queryables",
                                   "controller-restarted"])
def test_estop_works_in_every_state(tmp_path, state):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with contextlib.ExitStack() as stack:
        sec = stack.enter_context(authenticated_bus(endpoint=endpoint))
        c, rec = stack.enter_context(console(endpoint))
        if state == "controller-restarted":  # a first controller, killed; a squatter; then the real one again
            with stub_controller(endpoint, tmp_path):
                wait_for(lambda: health(c)["controller_online"], 20)
            sq = raw_session(endpoint, listen=True)
            forge_controller(sq)
            time.sleep(0.5)
            sq.close()
        loop = stack.enter_context(stub_controller(endpoint, tmp_path))
        wait_for(lambda: health(c)["controller_online"], 20)
        if state == "other-console-holds":
            b, _ = stack.enter_context(console(endpoint))
            wait_for(lambda: health(b)["controller_online"], 20)
            assert post(b, "/lease", OP2).status_code == 200
        if state == "latched":
            assert post(c, "/estop").status_code == 200
        if state in ("attacked", "forged-queryables"):
            stop = threading.Event()
            stack.callback(stop.set)
            for role in (None, "viewer", "console"):
                s = raw_session(endpoint, role, sec.passwords[role] if role else None)
                stack.callback(s.close)
                if state == "attacked":
                    attack(s, stop)
                else:
                    forge_controller(s)
            time.sleep(0.3)
        t0 = time.monotonic()
        r = post(c, "/estop")
        assert r.status_code == 200 and r.json()["accepted"] and "forged" not in r.text, r.text
        assert loop.supervisor.estop and time.monotonic() - t0 < 5.0  # (a loaded 2-core test machine)
        wait_for(lambda: (st := c.app.state.store.get("state")) is not None and st.estop, 5)
