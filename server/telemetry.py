"""Telemetry snapshot (one JSON dict, built once per push and shared by every WebSocket client),
per-run in-FoV ratio, and the health summary. Rates in Hz, ages in seconds, angles in degrees."""

from __future__ import annotations

import asyncio
import json
import time

import numpy as np

from controller.kinematics.camera import project_points
from server.schemas import StateOut, TipOut

STATE_FIELDS = tuple(StateOut.model_fields)  # the bus State's fields the page gets
TIP_FIELDS = tuple(k for k in TipOut.model_fields if k != "age_s")


class RunRatio:
    """In-FoV ratio of the current (or last) trajectory run, from state samples while running."""

    def __init__(self):
        self.samples = self.in_fov = 0
        self.running = False
        self.t_start = None
        self.t_last = None

    def update(self, state) -> None:
        if state is None:
            return
        running = state.motion == "running"
        if running and not self.running:
            self.samples = self.in_fov = 0
            self.t_start = state.t
        self.running = running
        if running and state.in_fov is not None and state.t != self.t_last:
            self.samples += 1
            self.in_fov += bool(state.in_fov)
            self.t_last = state.t

    def as_dict(self) -> dict:
        return {
            "in_fov_ratio": self.in_fov / self.samples if self.samples else None,
            "samples": self.samples,
            "running": self.running,
        }


def planned_pixels(path, s) -> list | None:
    """The planned tip path (N, 3) [m] as the estimated model sees it in the image: centre-adjusted
    pixels [px], None for points behind the camera; None without a path or a camera pose."""
    if path is None or s is None or s.camera_pose is None:
        return None
    uv = project_points(np.asarray(s.camera_pose), path)
    return [None if np.isnan(a) else [round(float(a), 1), round(float(b), 1)] for a, b in uv]


def snapshot(app) -> dict:
    """The telemetry message (``type: "telemetry"``) from the app's store, frames and lease."""
    st, now = app.state.store, time.monotonic()
    s = st.get("state")
    tip, params = st.get("tip"), st.get("params")
    age = st.age("state", now)
    app.state.run_ratio.update(s)
    fr = app.state.frames
    return {
        "type": "telemetry",
        "t_wall": time.time(),
        "online": st.online,
        "stale": age is None or age > app.state.settings.stale_after_s,
        "state_age_s": age,
        "state": None if s is None else {k: getattr(s, k) for k in STATE_FIELDS},
        "run": app.state.run_ratio.as_dict(),
        "tip": None if tip is None else {**{k: getattr(tip, k) for k in TIP_FIELDS}, "age_s": st.age("tip", now)},
        "tip_path": list(st.tip_path),
        "planned_px": planned_pixels(getattr(app.state, "planned_path", None), s),
        "param_error": None if params is None else params.error,
        "rates": {k: round(m.rate(now), 1) for k, m in st.rates.items()},
        "camera": {
            "seq": fr.seq,
            "width": fr.meta.get("width"),
            "height": fr.meta.get("height"),
            "age_s": None if fr.t_rx is None else now - fr.t_rx,
        },
        "lease": app.state.lease.info(),
        "setup": None if (su := st.get("setup")) is None else su.to_dict(),
        "events_total": st.event_count,
        "events": st.recent_events(15),
    }


def health(app) -> dict:
    """The ``GET /api/v1/health`` summary (see :class:`server.schemas.Health`)."""
    st, now = app.state.store, time.monotonic()
    s = st.get("state")
    age = st.age("state", now)

    def field(name):
        return None if s is None else getattr(s, name)

    return {
        "controller_online": st.online,
        "last_state_age_s": age,
        "stale": age is None or age > app.state.settings.stale_after_s,
        "loop_overruns": field("overruns"),
        "loop_period_s": field("period_s"),
        "loop_lateness_p99_s": field("lateness_p99_s"),
        "qp_failures": field("qp_failures"),
        "commands_rejected": field("commands_rejected"),
        **{k: None if (su := st.get("setup")) is None else getattr(su, k) for k in ("driver", "camera", "tracker")},
        "state_rate_hz": round(st.rates["state"].rate(now), 1),
        "tracker_rate_hz": round(st.rates["tip"].rate(now), 1),
        "camera_rate_hz": round(st.rates["camera"].rate(now), 1),
        "telemetry_clients": len(app.state.hub.clients),
        "mjpeg_clients": app.state.metrics.mjpeg_clients,
        "events_received": st.event_count,
        "events_lost": st.event_seq_gaps,
        "decode_errors": st.decode_errors,
    }


class TelemetryHub:
    """Per-client ``asyncio.Queue(maxsize=1)``: a slow client loses its own stale messages only."""

    def __init__(self):
        self.clients: set[asyncio.Queue] = set()

    def add(self) -> asyncio.Queue:
        q: asyncio.Queue = asyncio.Queue(maxsize=1)
        self.clients.add(q)
        return q

    def remove(self, q: asyncio.Queue) -> None:
        self.clients.discard(q)

    def broadcast(self, text: str) -> None:
        for q in self.clients:
            if q.full():
                try:
                    q.get_nowait()
                except asyncio.QueueEmpty:
                    pass
            q.put_nowait(text)


async def pump(app) -> None:
    """Build and fan out one snapshot every 1/telemetry_hz seconds (deadline-paced)."""
    period = 1.0 / app.state.settings.telemetry_hz
    hub: TelemetryHub = app.state.hub
    next_t = time.monotonic()
    while True:
        next_t += period
        try:
            snap = snapshot(app)
            if hub.clients:
                hub.broadcast(json.dumps(snap, separators=(",", ":")))
        except Exception:  # noqa: BLE001 - keep pushing
            import logging

            logging.getLogger(__name__).exception("telemetry snapshot failed")
        delay = next_t - time.monotonic()
        if delay < -period:
            next_t = time.monotonic()
        await asyncio.sleep(max(0.0, delay))
