"""The router deployment's Zenoh configurations: mutual TLS, one certificate per role.

deploy/make-certs.sh writes, into one certificates directory, ``ca.pem`` (the lab CA), ``router.pem``
and one ``<role>.pem`` + ``<role>-key.pem`` per role (:data:`controller.bus.rights.ROLES`), each with
the common name :data:`controller.bus.rights.DEFAULT_COMMON_NAMES` gives it. The router accepts only
TLS links whose client certificate the CA signed, and its ACL
(:func:`controller.bus.rights.router_access_control`) gives each link its role's rights by the
certificate's common name. ``fovcam bus router-config`` and ``fovcam bus config --certs`` print
these; deploy/zenoh/*.json5 are their output for the compose set-up (a test keeps them equal).
"""

from __future__ import annotations

from pathlib import Path

from controller.bus.rights import ROLES, router_access_control

SCOUTING_OFF = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
RETRY = {"timeout_ms": -1, "exit_on_failure": False,
         "retry": {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}}


def router_config(listen: list[str], certs_dir: str | Path, common_names: dict | None = None,
                  system: str = "*") -> dict:
    """A router listening on ``listen`` (``tls/...`` endpoints) with mTLS from ``certs_dir`` and
    the role ACL by common name (``common_names[role]``, default the make-certs.sh names)."""
    bad = [e for e in listen if not e.startswith("tls/")]
    if bad:
        raise ValueError(f"listen: {bad} are not tls/ endpoints; the router deployment takes mutual TLS only")
    d = Path(certs_dir)
    return {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": []},
        "scouting": SCOUTING_OFF,
        "transport": {"link": {"tls": {
            "root_ca_certificate": str(d / "ca.pem"),
            "listen_certificate": str(d / "router.pem"),
            "listen_private_key": str(d / "router-key.pem"),
            "enable_mtls": True,
            "close_link_on_expiration": True,
        }}},
        "access_control": router_access_control(common_names, system),
    }


def client_config(role: str, connect: list[str], certs_dir: str | Path, cert: str | None = None) -> dict:
    """A client of the router of ``role`` presenting ``<certs_dir>/<cert or role>.pem``."""
    if role not in ROLES:
        raise ValueError(f"role: {role!r} is not one of {ROLES}")
    bad = [e for e in connect if not e.startswith("tls/")]
    if bad or not connect:
        raise ValueError(f"connect: {bad or connect} must be tls/ endpoints of the router")
    d, name = Path(certs_dir), cert or role
    return {
        "mode": "client",
        "connect": {"endpoints": list(connect), **RETRY},
        "scouting": SCOUTING_OFF,
        "transport": {"link": {"tls": {
            "root_ca_certificate": str(d / "ca.pem"),
            "connect_certificate": str(d / f"{name}.pem"),
            "connect_private_key": str(d / f"{name}-key.pem"),
            "enable_mtls": True,
            "verify_name_on_connect": True,
        }}},
    }


__all__ = ["client_config", "router_config"]
