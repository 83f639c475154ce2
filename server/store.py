"""Thread-safe latest-value store between Zenoh callback threads and the asyncio/viser side.

Zenoh callbacks call ``put_*`` (cheap: they keep raw bytes and a receive time; JSON is decoded
lazily, at most once per new sample, by whoever reads first). Camera frames also wake the asyncio
loop through :meth:`FrameHub.publish` (``loop.call_soon_threadsafe``), so MJPEG viewers always get
the newest frame and never a queue ("latest frame wins"). Times: ``time.monotonic()`` seconds.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import threading
import time

from controller.bus.fields import ValidationError
from controller.bus.messages import Event, Frames, Params, Setup, State, Tip, parse_camera_attachment

log = logging.getLogger(__name__)


class _Slot:
    __slots__ = ("raw", "t_rx", "parsed", "count")

    def __init__(self):
        self.raw, self.t_rx, self.parsed, self.count = None, None, None, 0


class RateMeter:
    """Arrival rate [Hz] over the last ``window_s`` seconds."""

    def __init__(self, window_s: float = 2.0):
        self.window_s, self.times = window_s, collections.deque(maxlen=2048)

    def tick(self, t: float) -> None:
        self.times.append(t)

    def rate(self, now: float | None = None) -> float:
        now = time.monotonic() if now is None else now
        while self.times and self.times[0] < now - self.window_s:
            self.times.popleft()
        return len(self.times) / self.window_s


class StateStore:
    """Latest ``state``/``frames``/``tip``/``params`` per key, the event log, liveliness and rates."""

    DECODERS = {"state": State, "frames": Frames, "tip": Tip, "params": Params, "setup": Setup}

    def __init__(self, max_events: int = 500):
        self._lock = threading.Lock()
        self._slots = {k: _Slot() for k in self.DECODERS}
        self.events: collections.deque[dict] = collections.deque(maxlen=max_events)
        self.event_count = 0
        self.event_seq_gaps = 0  # events missing by sequence number (lost on the bus)
        self.event_seq_restarts = 0  # seq went back: a new controller
        self._last_event_seq: int | None = None
        self.decode_errors = 0
        self.online: bool = False
        self.online_changed = time.monotonic()
        self.rates = {"state": RateMeter(), "tip": RateMeter(), "camera": RateMeter()}
        self.tip_path: collections.deque[tuple[float, float]] = collections.deque(maxlen=64)

    # ------------------------------------------------------------ writers (Zenoh threads)
    def put(self, key: str, raw: bytes) -> None:
        now = time.monotonic()
        with self._lock:
            s = self._slots[key]
            s.raw, s.t_rx, s.parsed = raw, now, None
            s.count += 1
        if key in self.rates:
            self.rates[key].tick(now)

    def put_event(self, raw: bytes) -> None:
        try:
            ev = Event.from_json(raw).to_dict()
        except ValidationError:
            self.decode_errors += 1
            return
        with self._lock:
            self.events.append(ev)
            self.event_count += 1
            last, seq = self._last_event_seq, ev["seq"]
            if last is not None and seq > last + 1:
                self.event_seq_gaps += seq - last - 1
            elif last is not None and seq <= last:
                self.event_seq_restarts += 1
            self._last_event_seq = seq

    def set_online(self, online: bool) -> None:
        with self._lock:
            if online != self.online:
                self.online, self.online_changed = online, time.monotonic()

    # ------------------------------------------------------------ readers
    def get(self, key: str):
        """Latest decoded message of ``key`` (None if none or undecodable)."""
        with self._lock:
            s = self._slots[key]
            raw, parsed = s.raw, s.parsed
        if parsed is not None or raw is None:
            return parsed
        try:
            parsed = self.DECODERS[key].from_json(raw)
        except ValidationError as e:
            self.decode_errors += 1
            if self.decode_errors in (1, 10, 100):
                log.warning("undecodable %s sample: %s", key, e)
            return None
        with self._lock:
            if s.raw is raw:
                s.parsed = parsed
                if key == "tip" and parsed.u is not None and parsed.v is not None:
                    self.tip_path.append((parsed.u, parsed.v))
        return parsed

    def age(self, key: str, now: float | None = None) -> float | None:
        """Seconds since the last ``key`` sample, None if never received."""
        t = self._slots[key].t_rx
        return None if t is None else (time.monotonic() if now is None else now) - t

    def count(self, key: str) -> int:
        return self._slots[key].count

    def recent_events(self, n: int = 50) -> list[dict]:
        with self._lock:
            return list(self.events)[-n:]


class FrameHub:
    """Newest JPEG frame plus an asyncio "new frame" event (replaced on every frame)."""

    def __init__(self):
        self.jpeg: bytes | None = None
        self.meta: dict = {}
        self.seq = 0
        self.t_rx: float | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._event: asyncio.Event | None = None

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        """Attach to the asyncio loop that serves viewers (call from that loop)."""
        self._loop, self._event = loop, asyncio.Event()

    def publish(self, jpeg: bytes, attachment: bytes | None) -> None:
        """Zenoh thread: keep the frame, wake waiting viewers."""
        meta = {}
        if attachment:
            try:
                meta = parse_camera_attachment(attachment)
            except ValidationError:
                meta = {}
        self.jpeg, self.meta, self.t_rx = jpeg, meta, time.monotonic()
        self.seq += 1
        if self._loop is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(self._wake)
            except RuntimeError:  # loop closing during shutdown
                pass

    def _wake(self) -> None:
        ev, self._event = self._event, asyncio.Event()
        if ev is not None:
            ev.set()

    async def wait_new(self, last_seq: int, timeout_s: float = 2.0) -> bool:
        """Wait until a frame newer than ``last_seq`` exists; False on timeout."""
        if self.seq != last_seq and self.jpeg is not None:
            return True
        try:
            await asyncio.wait_for(self._event.wait(), timeout_s)
        except TimeoutError:
            return False
        return True
