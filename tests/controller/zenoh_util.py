"""Fixtures for the bus / loop tests (import them explicitly): free loopback ports, Zenoh peer sessions
with multicast and gossip scouting off."""

from __future__ import annotations

import socket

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
