"""Open Zenoh sessions and publish/serve JSON on them.

Defaults (docs/architecture.md "Processes"): the controller is a Zenoh *peer* listening on
``tcp/127.0.0.1:7447`` with multicast and gossip scouting off, so nothing leaves loopback unless
configured. ``FOVCAM_ZENOH_ENDPOINT`` overrides the endpoint; ``--zenoh-config FILE`` loads a
Zenoh JSON5 config and, unless that file sets ``mode`` itself, runs as a *client* of a router.
"""

from __future__ import annotations

import json
import logging
import os
import re
import threading
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path

import zenoh

from controller.bus.fields import ValidationError
from controller.bus.messages import Reply

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ENDPOINT_ENV = "FOVCAM_ZENOH_ENDPOINT"


def default_endpoint() -> str:
    """``$FOVCAM_ZENOH_ENDPOINT`` or ``tcp/127.0.0.1:7447``."""
    return os.environ.get(ENDPOINT_ENV) or DEFAULT_ENDPOINT


def make_config(mode: str = "peer", listen: Iterable[str] = (), connect: Iterable[str] = ()) -> zenoh.Config:
    """A Zenoh config with explicit endpoints and multicast + gossip scouting disabled."""
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"mode must be peer|client|router, got {mode!r}")
    return zenoh.Config.from_json5(json.dumps({
        "mode": mode,
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }))


def config_from_file(path: str | Path) -> zenoh.Config:
    """Load a Zenoh JSON5 config; mode defaults to ``client`` when the file does not set one."""
    text = Path(path).read_text()
    cfg = zenoh.Config.from_file(str(path))
    if not re.search(r"""(^|[{,\s])["']?mode["']?\s*:""", text):
        cfg.insert_json5("mode", '"client"')
    return cfg


def open_session(*, listen: bool = True, endpoint: str | None = None, config_file: str | Path | None = None,
                 mode: str = "peer", role: str | None = None, system: str = "sim",
                 secrets: str | Path | None = None, robot_keys=None) -> zenoh.Session:
    """Open a session.

    Args:
        listen: True (controller) listens on ``endpoint``; False (console, tests) connects to it.
        endpoint: Zenoh locator, default :func:`default_endpoint` (or the secrets' endpoint).
        config_file: a Zenoh config file; when given, ``listen``/``endpoint``/``mode`` are ignored.
        mode: ``peer`` (default) or ``client``.
        role: ``controller``/``console``/``viewer``/``twin``: join the authenticated bus with this
            role's credentials (:mod:`controller.bus.auth`); None: a plain session, no credentials.
        system: picks the default secrets file of ``role``.
        secrets: a secrets file (default ``$FOVCAM_BUS_SECRETS``, then the system's default file).
        robot_keys: the controller's ACL: ``(joint-state keys, command keys)`` of the robot bridge
            (a rig's ``[driver]``), None for the defaults (:func:`~controller.bus.rights.role_rights`).
    """
    if role is not None:
        return zenoh.open(auth_config(role, system=system, listen=listen, endpoint=endpoint,
                                      config_file=config_file, mode=mode, secrets=secrets, robot_keys=robot_keys))
    if config_file is not None:
        cfg = config_from_file(config_file)
    else:
        ep = endpoint or default_endpoint()
        cfg = make_config(mode, listen=[ep] if listen else [], connect=[] if listen else [ep])
    return zenoh.open(cfg)


def auth_config(role: str, *, system: str = "sim", listen: bool | None = None, endpoint: str | None = None,
                config_file: str | Path | None = None, mode: str = "peer",
                secrets: str | Path | None = None, robot_keys=None) -> zenoh.Config:
    """The Zenoh config of a process of ``role`` with its credentials applied.

    With ``config_file``: that file, plus the credentials if a secrets file is named (``secrets`` or
    ``$FOVCAM_BUS_SECRETS``); the router deployment's own mTLS/ACL otherwise. Without: the
    controller listens (creating the system's default secrets if there are none) on ``endpoint``,
    ``$FOVCAM_ZENOH_ENDPOINT`` or the secrets' endpoint (a Unix socket in their private directory);
    other roles connect there. A client role without any secrets gets a plain session (which an
    authenticated controller refuses) and a warning.
    """
    from controller.bus import auth

    listen = role == "controller" if listen is None else listen
    if config_file is not None:
        cfg = config_from_file(config_file)
        named = secrets or os.environ.get(auth.SECRETS_ENV)
        if named:
            text = Path(config_file).read_text()
            auth.apply_credentials(cfg, auth.load_secrets(named), role, acl="access_control" not in text, system=system,
                                   robot_keys=robot_keys)
        return cfg
    sec = auth.find_secrets(role, system, secrets, create=listen)
    ep = endpoint or os.environ.get(ENDPOINT_ENV) or (sec.endpoint if sec else DEFAULT_ENDPOINT)
    if sec is None:
        log.warning("no bus secrets (%s or %s): connecting to %s without credentials",
                    auth.SECRETS_ENV, auth.default_secrets_path(system), ep)
        return make_config(mode, listen=[ep] if listen else [], connect=[] if listen else [ep])
    if listen:
        auth.remove_stale_socket(ep)
    d = auth.role_config(sec, role, ep, mode, system, robot_keys)
    if listen != (role == "controller"):
        d["listen"]["endpoints"], d["connect"]["endpoints"] = (([ep], []) if listen else ([], [ep]))
    return zenoh.Config.from_json5(json.dumps(d))


class JsonPublisher:
    """Publisher of bus messages (objects with ``to_json``) or raw bytes on one key.

    ``congestion_control`` is DROP by default: telemetry must never block the control loop; a
    process without one (a replay) may ``block`` instead and lose nothing.
    """

    def __init__(self, session: zenoh.Session, key: str, *, express: bool = True,
                 encoding: zenoh.Encoding = zenoh.Encoding.APPLICATION_JSON,
                 priority: zenoh.Priority = zenoh.Priority.DATA, block: bool = False):
        self.key = key
        cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
        self._pub = session.declare_publisher(key, encoding=encoding, congestion_control=cc, priority=priority,
                                              express=express)
        self.errors = 0

    def put(self, msg, attachment: bytes | None = None) -> bool:
        """Publish; returns False (and counts) instead of raising, so a bus hiccup never stops a tick."""
        try:
            data = msg if isinstance(msg, (bytes, bytearray, str)) else msg.to_json()
            self._pub.put(data, attachment=attachment)
            return True
        except Exception:
            self.errors += 1
            if self.errors in (1, 10, 100) or self.errors % 1000 == 0:
                log.exception("publish on %s failed (%d so far)", self.key, self.errors)
            return False

    def undeclare(self) -> None:
        self._pub.undeclare()


CommandHandler = Callable[[str, bytes], Reply]


def declare_json_queryable(session: zenoh.Session, key_expr: str, handler: CommandHandler):
    """Serve ``key_expr`` (e.g. ``fovcam/sim/cmd/**``); ``handler(key, payload) -> Reply``.

    The handler runs on a Zenoh callback thread. A :class:`ValidationError` becomes
    ``accepted: false`` with its message; any other exception is logged and answered likewise,
    so every query gets exactly one JSON reply.
    """
    lock = threading.Lock()

    def answer(key: str, payload: bytes) -> Reply:
        try:
            with lock:  # commands are validated one at a time, in arrival order
                return handler(key, payload)
        except ValidationError as e:
            return Reply.reject(e)
        except Exception as e:
            # log the traceback as text: a record holding exc_info (log capture keeps records)
            # would keep the frames, and through f_back the Query, alive; Zenoh finalises a query
            # only when it is dropped, so the caller would wait for its timeout
            log.error("command handler failed on %s\n%s", key, traceback.format_exc())
            return Reply(False, f"internal error: {type(e).__name__}: {e}")

    def on_query(query: zenoh.Query) -> None:
        key = str(query.key_expr)
        payload = query.payload.to_bytes() if query.payload is not None else b""
        reply = answer(key, payload)
        try:
            query.reply(query.key_expr, reply.to_json(), encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception:
            log.error("could not reply to %s\n%s", key, traceback.format_exc())

    return session.declare_queryable(key_expr, on_query)


def request(session: zenoh.Session, key: str, payload: bytes | str | dict | None = None,
            timeout_s: float = 2.0) -> Reply:
    """Send one command query and return its :class:`Reply` (``accepted: false`` on no reply)."""
    if isinstance(payload, dict):
        payload = json.dumps(payload)
    kwargs = {"timeout": timeout_s}
    if payload is not None:
        kwargs["payload"] = payload
    for r in session.get(key, **kwargs):
        if r.ok is not None:
            return Reply.from_json(r.ok.payload.to_bytes())
        return Reply(False, f"error reply: {r.err.payload.to_string()}")
    return Reply(False, f"no reply from {key} within {timeout_s} s")
