"""The console's view of the controller's lease (:mod:`controller.runtime.lease`).

Same interface as :class:`server.auth.Lease` (``current``, ``acquire``, ``renew``, ``release``,
``info``), so routes and the ``lease_holder`` dependency are unchanged, but the controller
arbitrates: ``acquire``/``release`` are ``cmd/lease`` queries, the holder is what the controller
publishes on ``fovcam/<system>/lease``, and a thread renews this server's lease every ``ttl/3``
while its operator is active (any request of theirs within ``operator_ttl_s``); then it releases
it. A holder on another console reads ``"<operator>@<server>"``, which never equals a local name.
"""

from __future__ import annotations

import logging
import secrets
import threading
import time

from controller.bus.messages import Reply
from controller.runtime.commands import payload as command_payload

log = logging.getLogger(__name__)


class ControllerLeaseView:
    """Args: ``bridge`` (:class:`server.bridge.Bridge`: ``command``, ``server_id``, ``lease_state``),
    ``operator_ttl_s`` [s]: how long this console keeps renewing without a request from the holder."""

    def __init__(self, bridge, operator_ttl_s: float):
        self._bridge = bridge if callable(bridge) else (lambda: bridge)  # the app's bridge exists only once started
        self.operator_ttl_s = operator_ttl_s
        self.mine: dict | None = None  # {"operator", "lease", "active"}: what this console holds
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def bridge(self):
        return self._bridge()

    # ------------------------------------------------------------ what the controller says
    def _published(self) -> dict | None:
        st = getattr(self.bridge, "lease_state", None)
        return st if isinstance(st, dict) else None

    def holder(self) -> dict | None:
        """The controller's holder ``{"server", "operator"}`` (None: free or not known)."""
        st = self._published()
        return st.get("holder") if st else None

    def current(self) -> str | None:
        h = self.holder()
        if h is None:
            return None
        if h.get("server") == getattr(self.bridge, "server_id", None):
            with self._lock:
                if self.mine is not None and self.mine["operator"] == h.get("operator"):
                    return self.mine["operator"]
        return f"{h.get('operator')}@{h.get('server')}"

    def sender(self, who=None) -> dict:
        """The ``sender`` of a command sent on behalf of ``who`` (a Principal or None)."""
        s = {"server": getattr(self.bridge, "server_id", "console")}
        if who is not None:
            s["operator"] = who.name
            with self._lock:
                if self.mine is not None and self.mine["operator"] == who.name:
                    s["lease"] = self.mine["lease"]
        return s

    # ------------------------------------------------------------ lease calls (blocking)
    def _query(self, action: str, operator: str, token: str, force: bool = False):
        bridge = self.bridge
        if bridge is None:
            return Reply(False, "console has no Zenoh session")
        body = command_payload("lease", action=action, force=force,
                               sender={"server": bridge.server_id, "operator": operator, "lease": token})
        reply = bridge.command("lease", body)
        if reply.accepted and isinstance(reply.data, dict):
            bridge.lease_state = reply.data  # do not wait for the next publication
        return reply

    def acquire(self, who, force: bool = False) -> tuple[bool, str | None]:
        with self._lock:
            mine = self.mine if self.mine is not None and self.mine["operator"] == who.name else None
        token = mine["lease"] if mine else secrets.token_urlsafe(18)
        reply = self._query("acquire", who.name, token, force=force and who.at_least("admin"))
        if not reply.accepted:
            if mine:
                with self._lock:
                    self.mine = None
            return False, self.current() or reply.reason.removeprefix("lease: ")
        with self._lock:
            self.mine = {"operator": who.name, "lease": token, "active": time.monotonic()}
        self._ensure_thread()
        return True, who.name

    def renew(self, who) -> None:
        """A request of ``who``: they are still active (the bus renewal runs in the thread)."""
        with self._lock:
            if self.mine is not None and self.mine["operator"] == who.name:
                self.mine["active"] = time.monotonic()

    def release(self, who) -> bool:
        with self._lock:
            mine = self.mine if self.mine is not None and self.mine["operator"] == who.name else None
        if mine is None:
            if self.holder() is None or not who.at_least("admin"):
                return False
            reply = self._query("release", who.name, secrets.token_urlsafe(18), force=True)
            if reply.accepted:
                with self._lock:
                    self.mine = None  # whoever of ours held it, it is gone
            return reply.accepted
        reply = self._query("release", who.name, mine["lease"])
        with self._lock:
            self.mine = None
        return reply.accepted

    def info(self) -> dict:
        st = self._published()
        return {"holder": self.current(), "expires_in_s": st.get("expires_in_s") if st and st.get("holder") else None}

    # ------------------------------------------------------------ renewal
    def _ensure_thread(self) -> None:
        if self._thread is None or not self._thread.is_alive():
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="lease-renew", daemon=True)
            self._thread.start()
        self._wake.set()

    def _run(self) -> None:
        while not self._stop.is_set():
            st = self._published() or {}
            self._wake.wait(max(0.2, float(st.get("ttl_s") or 10.0) / 3))
            self._wake.clear()
            with self._lock:
                mine = dict(self.mine) if self.mine is not None else None
            if mine is None or self._stop.is_set():
                continue
            if time.monotonic() - mine["active"] > self.operator_ttl_s:
                log.info("lease of %s: no request for %g s, releasing", mine["operator"], self.operator_ttl_s)
                self._query("release", mine["operator"], mine["lease"])
                with self._lock:
                    if self.mine is not None and self.mine["lease"] == mine["lease"]:
                        self.mine = None
                continue
            reply = self._query("renew", mine["operator"], mine["lease"])
            if not reply.accepted and not reply.reason.startswith("no reply"):
                log.warning("lease of %s lost: %s", mine["operator"], reply.reason)
                with self._lock:
                    if self.mine is not None and self.mine["lease"] == mine["lease"]:
                        self.mine = None

    def close(self) -> None:
        """Stop renewing and release what this console holds (best effort)."""
        self._stop.set()
        self._wake.set()
        with self._lock:
            mine, self.mine = self.mine, None
        if mine is not None and getattr(self.bridge, "session", None) is not None:
            try:
                self._query("release", mine["operator"], mine["lease"])
            except Exception:  # noqa: BLE001
                log.debug("lease release at close failed", exc_info=True)

