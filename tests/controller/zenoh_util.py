"""Fixtures for the bus / loop tests (import them explicitly): free loopback ports, Zenoh peer sessions
with multicast and gossip scouting off."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import tempfile

import pytest


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def zenoh_pair(endpoint):
    """(listener, connector): two peer sessions on loopback, multicast + gossip scouting off."""
    from controller.bus.session import open_session

    a = open_session(listen=True, endpoint=endpoint)
    b = open_session(listen=False, endpoint=endpoint)
    yield a, b
    b.close()
    a.close()


@contextlib.contextmanager
def authenticated_bus(system: str = "sim", endpoint: str | None = None):
    """Fresh bus secrets (:mod:`controller.bus.auth`) in a private temporary directory, named by
    ``$FOVCAM_BUS_SECRETS`` in this process (so child processes and the console's bridge use them)
    until the block ends; yields the :class:`~controller.bus.auth.BusSecrets`."""
    from controller.bus.auth import SECRETS_ENV, create_secrets

    d = tempfile.mkdtemp(prefix="fovcam-bus-")
    old = os.environ.get(SECRETS_ENV)
    try:
        sec = create_secrets(system, os.path.join(d, "bus"), endpoint)
        os.environ[SECRETS_ENV] = str(sec.path)
        yield sec
    finally:
        if old is None:
            os.environ.pop(SECRETS_ENV, None)
        else:
            os.environ[SECRETS_ENV] = old
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def bus(endpoint):
    """An authenticated bus on ``endpoint`` (TCP, loopback): the secrets, in the environment."""
    with authenticated_bus(endpoint=endpoint) as sec:
        yield sec


def take_lease(session, system: str = "sim", operator: str = "tests", timeout_s: float = 5.0) -> dict:
    """Acquire the controller's lease over ``session``; returns the ``sender`` to put in commands."""
    import secrets

    from controller.bus.keys import Keys
    from controller.bus.session import request
    from controller.runtime.commands import payload

    sender = {"server": "tests", "operator": operator, "lease": secrets.token_urlsafe(18)}
    r = request(session, Keys(system).cmd("lease"), payload("lease", action="acquire", sender=sender),
                timeout_s=timeout_s)
    assert r.accepted, r
    return sender


@contextlib.contextmanager
def stub_controller(endpoint: str, runs_dir, role: str | None = "controller", period_s: float = 0.01):
    """An in-process ControlLoop (stub core, 16 joints) stepping every ``period_s`` on a session
    listening on ``endpoint`` (authenticated with ``role``'s credentials; None: plain)."""
    from controller.bus.session import open_session
    from controller.runtime.loop import ControlLoop
    from tests.doubles import IntegratorDriver, StubCore, stepping

    session = open_session(listen=True, endpoint=endpoint, role=role)
    loop = ControlLoop(StubCore(), IntegratorDriver(16, dt=0.004), rate_hz=250, runs_dir=runs_dir, record=None)
    loop.attach_bus(session)
    try:
        with stepping(loop, period_s):
            yield loop
    finally:
        loop.close()
        session.close()


def raw_session(endpoint: str, user: str | None = None, password: str | None = None, *, listen: bool = False,
                dictionary_file: str | None = None):
    """A hostile or hand-made Zenoh peer: connects to (or ``listen``s on) ``endpoint`` with the given
    user/password (None: no credentials) and optional dictionary; scouting off."""
    import json

    import zenoh

    cfg = {"mode": "peer", ("listen" if listen else "connect"): {"endpoints": [endpoint]},
           "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    up = {"user": user, "password": password} if user is not None else {}
    if dictionary_file:
        up["dictionary_file"] = str(dictionary_file)
    if up:
        cfg["transport"] = {"auth": {"usrpwd": up}}
    return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
