"""uvicorn as the console runs it: h11 with a header deadline, keep-alive and header-size limits.

- ``settings.header_timeout_s`` [s]: each request's headers must be complete within this time of
  the connection opening (or, on a kept-alive connection, of the request's first byte); else the
  server answers 408 and closes. uvicorn alone has no such deadline: a client dripping one header
  byte a second would hold its connection forever (slowloris).
- ``settings.keep_alive_s`` [s]: an idle keep-alive connection is closed (uvicorn
  ``timeout_keep_alive``).
- ``settings.max_header_bytes`` [bytes]: a header block still incomplete beyond this size is refused
  with 400 (h11 ``max_incomplete_event_size``); a complete one, with 431 by the guard.
Body size and body time are limited per request by :class:`server.guard.Guard`.
"""

from __future__ import annotations

import logging

import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol

log = logging.getLogger(__name__)
TIMEOUT_408 = (
    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\nconnection: close\r\n"
    b"content-length: %d\r\n\r\n%s"
)


class TimedH11(H11Protocol):
    """H11Protocol plus a deadline for each request's headers (``header_timeout_s`` [s])."""

    header_timeout_s = 10.0

    def connection_made(self, transport) -> None:
        self._hdr_timer, self._armed_for = None, None
        super().connection_made(transport)
        self._arm()

    def _arm(self) -> None:
        self._disarm()
        self._armed_for = self.cycle  # a new request replaces self.cycle
        self._hdr_timer = self.loop.call_later(self.header_timeout_s, self._on_header_timeout)

    def _disarm(self) -> None:
        if self._hdr_timer is not None:
            self._hdr_timer.cancel()
            self._hdr_timer = None

    def handle_events(self) -> None:
        super().handle_events()
        upgraded = self.transport.get_protocol() is not self  # a WebSocket took the connection
        if self._hdr_timer is not None and (upgraded or self.cycle is not self._armed_for):
            self._disarm()

    def data_received(self, data: bytes) -> None:
        if self._hdr_timer is None and (self.cycle is None or self.cycle.response_complete):
            self._arm()  # the first bytes of the next request on a kept-alive connection
        super().data_received(data)

    def connection_lost(self, exc) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _on_header_timeout(self) -> None:
        self._hdr_timer = None
        if self.transport.is_closing() or self.transport.get_protocol() is not self:
            return
        busy = self.cycle is not None and not self.cycle.response_complete
        if self.cycle is not self._armed_for or busy:
            return  # a request arrived (pipelined): its own response re-arms
        body = b'{"detail": "headers: not complete within %g s"}' % self.header_timeout_s
        self.transport.write(TIMEOUT_408 % (len(body), body))
        self.transport.close()


def protocol(header_timeout_s: float) -> type[TimedH11]:
    """A :class:`TimedH11` subclass with the given deadline [s] (uvicorn takes a class)."""
    return type("TimedH11", (TimedH11,), {"header_timeout_s": float(header_timeout_s)})


def config(app, settings, **kw) -> uvicorn.Config:
    """The uvicorn config of the console: one worker, h11, the limits above; ``kw`` overrides."""
    opts = dict(
        host=settings.host,
        port=settings.port,
        http=protocol(settings.header_timeout_s),
        ws="websockets-sansio",
        timeout_keep_alive=settings.keep_alive_s,
        h11_max_incomplete_event_size=settings.max_header_bytes,
        log_level="warning",
    )
    return uvicorn.Config(app, **{**opts, **kw})
