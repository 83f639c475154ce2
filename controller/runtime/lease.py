"""The operator lease, held and arbitrated by the controller: one per robot, across all consoles.

Wire format: :mod:`controller.bus.lease`. A console acquires the lease on ``cmd/lease`` with a
random token of its own in ``sender.lease``; the holder renews it (every ``ttl_s`` / 3; it lapses
``ttl_s`` after the last renewal or accepted command) and puts the token in the ``sender`` of every
command. :class:`LeaseGate` wraps the controller's ``cmd/**`` handler: every command but ``estop``
needs the holder's token, otherwise it is refused naming the holder; ``estop`` is always passed
through (any authenticated console may stop the robot). The holder is published on
``fovcam/<system>/lease`` on every change and once a second.
"""

from __future__ import annotations

import json
import logging
import secrets
import threading
import time
from collections.abc import Callable

from controller.bus.fields import ValidationError, string
from controller.bus.lease import LEASE_SCHEMA, lease_key
from controller.bus.messages import Reply, parse_object
from controller.runtime.commands import COMMAND_NAMES, MAX_COMMAND_BYTES

log = logging.getLogger(__name__)

LEASE_COMMAND = "lease"
FREE_COMMANDS = frozenset({"estop"})  # never refused for want of the lease
ACTIONS = ("acquire", "renew", "release")
DEFAULT_TTL_S = 10.0
MAX_SENDER_CHARS = 200


def parse_sender(d: dict) -> dict | None:
    """The ``sender`` object of a command (None if absent); strings only, bounded."""
    s = d.get("sender")
    if s is None:
        return None
    if not isinstance(s, dict):
        raise ValidationError("sender", "must be an object {server, operator, lease}")
    out = {}
    for k in ("server", "operator", "lease"):
        if s.get(k) is not None:
            out[k] = string(s, k, max_len=MAX_SENDER_CHARS)
    return out


def who(sender: dict | None) -> str:
    if not sender:
        return "an unnamed sender"
    return f"{sender.get('operator') or '?'}@{sender.get('server') or '?'}"


class ControllerLease:
    """The lease state (thread-safe); ``clock`` is monotonic seconds."""

    def __init__(self, ttl_s: float = DEFAULT_TTL_S, clock: Callable[[], float] = time.monotonic):
        self.ttl_s, self.clock = ttl_s, clock
        self.holder: dict | None = None  # {"server", "operator", "lease"}
        self.expires = 0.0
        self.lock = threading.Lock()
        self.changed = threading.Event()

    def _current(self) -> dict | None:
        if self.holder is not None and self.clock() > self.expires:
            log.info("lease of %s expired", who(self.holder))
            self.holder = None
            self.changed.set()
        return self.holder

    def holds(self, sender: dict | None) -> bool:
        h = self._current()
        tok = (sender or {}).get("lease")
        return h is not None and tok is not None and secrets.compare_digest(h["lease"].encode(), tok.encode())

    def handle(self, payload: bytes | str | dict) -> Reply:
        """One ``cmd/lease`` query."""
        d = parse_object(payload, f"fovcam.cmd.{LEASE_COMMAND}")
        action = string(d, "action", choices=ACTIONS)
        sender = parse_sender(d)
        if not sender or not sender.get("lease") or len(sender["lease"]) < 16:
            raise ValidationError("sender.lease", "a lease token of >= 16 characters is required")
        force = d.get("force") is True
        with self.lock:
            h = self._current()
            mine = self.holds(sender)
            if action == "release":
                if h is None:
                    return Reply(True, "lease: not held", self.info())
                if not (mine or force):
                    raise ValidationError("lease", f"held by {who(h)}")
                self.holder = None
                self.changed.set()
                log.info("lease released by %s", who(sender))
                return Reply(True, "lease released", self.info())
            if action == "renew" and not mine:
                raise ValidationError("lease", f"held by {who(h)}" if h else "not held (expired or released)")
            if h is not None and not mine and not force:
                raise ValidationError("lease", f"held by {who(h)}")
            if not mine:
                log.info("lease %s by %s%s", "taken" if h is None else "broken", who(sender),
                         "" if h is None else f" (was {who(h)})")
                self.changed.set()
            self.holder = {k: sender.get(k) for k in ("server", "operator", "lease")}
            self.expires = self.clock() + self.ttl_s
            return Reply(True, f"lease held by {who(sender)}", self.info())

    def check(self, name: str, sender: dict | None) -> None:
        """Raise unless ``sender`` may send command ``name`` now (renews the holder's lease)."""
        if name in FREE_COMMANDS:
            return
        with self.lock:
            h = self._current()
            if not self.holds(sender):
                raise ValidationError("lease", f"held by {who(h)}" if h else
                                      "not held: acquire it on cmd/lease first")
            self.expires = self.clock() + self.ttl_s

    def info(self) -> dict:
        h = self._current()
        return {"schema": LEASE_SCHEMA, "version": 1, "ttl_s": self.ttl_s,
                "holder": None if h is None else {"server": h.get("server"), "operator": h.get("operator")},
                "expires_in_s": None if h is None else max(0.0, self.expires - self.clock())}


class LeaseGate:
    """The ``cmd/**`` handler in front of ``handler(key_or_name, payload)``: serves ``cmd/lease``,
    checks the sender's lease, and publishes the holder (a 1 Hz thread, and on every change)."""

    def __init__(self, keys, handler: Callable[[str, bytes | dict], Reply], lease: ControllerLease | None = None,
                 on_reject: Callable[[], None] | None = None):
        """``on_reject`` is called for each command this gate refuses itself (the handler counts its own)."""
        self.keys, self.handler, self.lease = keys, handler, lease or ControllerLease()
        self.on_reject = on_reject
        self.max_bytes = MAX_COMMAND_BYTES
        self._pub = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __call__(self, key: str, payload: bytes) -> Reply:
        try:
            return self._gate(key, payload)
        except ValidationError:
            if self.on_reject is not None:
                self.on_reject()
            raise

    def _gate(self, key: str, payload: bytes) -> Reply:
        try:
            name = self.keys.command_name(key)
        except ValueError as e:
            raise ValidationError("command", str(e)) from None
        if name == LEASE_COMMAND:
            reply = self.lease.handle(payload)
            self._publish()
            return reply
        if name in FREE_COMMANDS or name not in COMMAND_NAMES:
            return self.handler(key, payload)  # e-stop always; an unknown name is rejected there
        if len(payload) > self.max_bytes:
            raise ValidationError("payload", f"{len(payload)} bytes exceed the limit of {self.max_bytes} bytes")
        try:
            d = json.loads(payload)
        except (ValueError, UnicodeDecodeError, RecursionError):
            return self.handler(key, payload)  # let the command's own parser name the error
        self.lease.check(name, parse_sender(d) if isinstance(d, dict) else None)
        return self.handler(key, d)

    # ------------------------------------------------------------------ publishing
    def start(self, session) -> None:
        from controller.bus.session import JsonPublisher

        self._pub = JsonPublisher(session, lease_key(self.keys.base))
        self._thread = threading.Thread(target=self._run, name="lease", daemon=True)
        self._thread.start()

    def _publish(self) -> None:
        if self._pub is not None:
            self._pub.put(json.dumps(self.lease.info()))

    def _run(self) -> None:
        while not self._stop.is_set():
            self.lease.changed.wait(1.0)
            self.lease.changed.clear()
            with self.lease.lock:
                self.lease._current()  # notice an expiry
            self._publish()

    def stop(self) -> None:
        self._stop.set()
        self.lease.changed.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self._pub is not None:
            try:
                self._pub.undeclare()
            except Exception:  # noqa: BLE001
                log.debug("lease publisher undeclare failed", exc_info=True)
        self._pub = self._thread = None


__all__ = ["ControllerLease", "LEASE_COMMAND", "LeaseGate", "lease_key", "parse_sender"]
