"""The console's Zenoh side: one session, subscribers into :class:`~server.store.StateStore` /
:class:`~server.store.FrameHub`, the controller's liveliness, and command queries.

Callbacks run on Zenoh threads and only store bytes (exceptions are caught and counted, since
Zenoh would print and swallow them). Commands are blocking Zenoh ``get``s: call
:meth:`Bridge.command` through ``asyncio.to_thread`` from async code.
"""

from __future__ import annotations

import logging
import os

from controller.bus.keys import Keys
from controller.bus.lease import lease_key, parse_lease
from controller.bus.messages import Reply
from controller.bus.session import DEFAULT_ENDPOINT, ENDPOINT_ENV, open_session, request

log = logging.getLogger(__name__)


class Bridge:
    """Args: ``settings`` (:class:`~server.settings.Settings`), ``store``, ``frames``."""

    def __init__(self, settings, store, frames):
        self.settings, self.store, self.frames = settings, store, frames
        self.keys = Keys(settings.system)
        self.session = None
        self._decls: list = []
        self.callback_errors = 0
        self.server_id = os.environ.get("FOVCAM_SERVER_ID") or "console"  # + the session id once open
        self.lease_state: dict | None = None  # the controller's last ``lease`` publication

    def _guard(self, fn):
        def cb(sample):
            try:
                fn(sample)
            except Exception:  # noqa: BLE001 - never let a callback die silently
                self.callback_errors += 1
                if self.callback_errors in (1, 10, 100):
                    log.exception("zenoh callback failed")

        return cb

    def open(self) -> None:
        import zenoh

        s = self.settings
        # the settings' built-in default endpoint yields to the bus secrets' one (a Unix socket)
        ep = None if s.zenoh_endpoint == DEFAULT_ENDPOINT and not os.environ.get(ENDPOINT_ENV) else s.zenoh_endpoint
        self.session = open_session(listen=False, endpoint=ep, config_file=s.zenoh_config, role="console",
                                    system=s.system)
        if "FOVCAM_SERVER_ID" not in os.environ:
            self.server_id = f"console-{str(self.session.info.zid())[:8]}"
        k, st = self.keys, self.store
        subs = [
            (k.state, lambda smp: st.put("state", smp.payload.to_bytes())),
            (k.frames, lambda smp: st.put("frames", smp.payload.to_bytes())),
            (k.tip, lambda smp: st.put("tip", smp.payload.to_bytes())),
            (k.params, lambda smp: st.put("params", smp.payload.to_bytes())),
            (k.setup, lambda smp: st.put("setup", smp.payload.to_bytes())),
            (k.events, lambda smp: st.put_event(smp.payload.to_bytes())),
            (k.camera_jpeg, self._on_camera),
            (lease_key(k.base), lambda smp: setattr(self, "lease_state", parse_lease(smp.payload.to_bytes()))),
        ]
        for key, fn in subs:
            self._decls.append(self.session.declare_subscriber(key, self._guard(fn)))

        def on_alive(smp):
            st.set_online(smp.kind == zenoh.SampleKind.PUT)
            if smp.kind != zenoh.SampleKind.PUT:
                self.lease_state = None  # a new controller starts with no lease

        self._decls.append(
            self.session.liveliness().declare_subscriber(k.alive, self._guard(on_alive), history=True)
        )

    def _on_camera(self, smp) -> None:
        att = smp.attachment.to_bytes() if smp.attachment is not None else None
        self.store.rates["camera"].tick(__import__("time").monotonic())
        self.frames.publish(smp.payload.to_bytes(), att)

    def command(self, name: str, payload: dict, sender: dict | None = None) -> Reply:
        """Blocking query to ``cmd/<name>``; :class:`Reply` (``accepted: false`` on timeout).
        ``sender`` (who sends it, with the lease token) goes into the payload."""
        if self.session is None:
            return Reply(False, "console has no Zenoh session")
        if sender is not None:
            payload = {**payload, "sender": sender}
        return request(self.session, self.keys.cmd(name), payload, timeout_s=self.settings.command_timeout_s)

    def close(self) -> None:
        for d in self._decls:
            try:
                d.undeclare()
            except Exception:  # noqa: BLE001
                log.debug("undeclare failed", exc_info=True)
        self._decls = []
        if self.session is not None:
            self.session.close()
            self.session = None
