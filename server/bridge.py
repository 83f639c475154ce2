"""The console's Zenoh side: one session, subscribers into :class:`~server.store.StateStore` /
:class:`~server.store.FrameHub`, the controller's liveliness, and command queries.

Callbacks run on Zenoh threads and only store bytes (exceptions are caught and counted, since
Zenoh would print and swallow them). Commands are blocking Zenoh ``get``s: call
:meth:`Bridge.command` through ``asyncio.to_thread`` from async code.
"""

from __future__ import annotations

import logging

from controller.bus.keys import Keys
from controller.bus.messages import Reply
from controller.bus.session import open_session, request

log = logging.getLogger(__name__)


class Bridge:
    """Args: ``settings`` (:class:`~server.settings.Settings`), ``store``, ``frames``."""

    def __init__(self, settings, store, frames):
        self.settings, self.store, self.frames = settings, store, frames
        self.keys = Keys(settings.system)
        self.session = None
        self._decls: list = []
        self.callback_errors = 0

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
        self.session = open_session(listen=False, endpoint=s.zenoh_endpoint, config_file=s.zenoh_config)
        k, st = self.keys, self.store
        subs = [
            (k.state, lambda smp: st.put("state", smp.payload.to_bytes())),
            (k.frames, lambda smp: st.put("frames", smp.payload.to_bytes())),
            (k.tip, lambda smp: st.put("tip", smp.payload.to_bytes())),
            (k.params, lambda smp: st.put("params", smp.payload.to_bytes())),
            (k.events, lambda smp: st.put_event(smp.payload.to_bytes())),
            (k.camera_jpeg, self._on_camera),
        ]
        for key, fn in subs:
            self._decls.append(self.session.declare_subscriber(key, self._guard(fn)))

        def on_alive(smp):
            st.set_online(smp.kind == zenoh.SampleKind.PUT)

        self._decls.append(
            self.session.liveliness().declare_subscriber(k.alive, self._guard(on_alive), history=True)
        )

    def _on_camera(self, smp) -> None:
        att = smp.attachment.to_bytes() if smp.attachment is not None else None
        self.store.rates["camera"].tick(__import__("time").monotonic())
        self.frames.publish(smp.payload.to_bytes(), att)

    def command(self, name: str, payload: dict) -> Reply:
        """Blocking query to ``cmd/<name>``; :class:`Reply` (``accepted: false`` on timeout)."""
        if self.session is None:
            return Reply(False, "console has no Zenoh session")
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
