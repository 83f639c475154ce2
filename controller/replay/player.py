"""Publish a :class:`~controller.replay.timeline.Timeline` on the bus as its controller did: the same
keys, payloads and priorities (``state`` with its publish-time attachment, ``frames``,
``camera/jpeg``, ``tip``, ``params``, ``events``, ``setup`` at 1 Hz, the ``alive`` token), paced by
the wall clock at ``speed`` × real time. Publishers block rather than drop (there is no control
loop to protect), so a subscriber that keeps up sees every sample. Every ``cmd/**`` query is
answered ``accepted: false`` with a reason naming the replay: nothing can be commanded through it."""

from __future__ import annotations

import logging
import threading
import time
from functools import partial

from controller.bus.keys import Keys
from controller.bus.messages import Reply, Setup

log = logging.getLogger(__name__)

__all__ = ["ReplayPlayer", "refusal"]


def refusal(system: str, run_id: str) -> str:
    return f"system {system!r} is a replay of run {run_id!r}: commands are refused (stop the replay to control a robot)"


class ReplayPlayer:
    """Replays ``timeline`` (run ``run_id``) as system ``system`` on ``session``."""

    def __init__(self, session, timeline, run_id: str, system: str = "sim"):
        import zenoh

        from controller.bus.session import JsonPublisher, declare_json_queryable

        self.timeline, self.run_id, self.keys = timeline, run_id, Keys(system)
        k = self.keys
        pub = partial(JsonPublisher, session, block=True)  # no control loop to protect: lose nothing
        self.publishers = {"state": pub(k.state, priority=zenoh.Priority.REAL_TIME), "frames": pub(k.frames),
                           "tip": pub(k.tip), "params": pub(k.params),
                           "events": pub(k.events, priority=zenoh.Priority.DATA_HIGH), "setup": pub(k.setup),
                           "camera": pub(k.camera_jpeg, encoding=zenoh.Encoding.IMAGE_JPEG, express=False)}
        s = timeline.setup or {}
        self.setup = Setup(driver="replay", camera=str(s.get("camera", "none")), tracker=str(s.get("tracker", "none")),
                           rate_hz=timeline.rate_hz, rig=str(s.get("rig", ""))[:128])
        self.refused = 0  # cmd/** queries answered
        self.published = 0  # samples put on the bus
        self._queryable = declare_json_queryable(session, k.cmd_all, self._refuse)
        self._token = session.liveliness().declare_token(k.alive)

    def _refuse(self, key: str, payload: bytes) -> Reply:
        self.refused += 1
        return Reply(False, refusal(self.keys.system, self.run_id))

    def play(self, speed: float = 1.0, t_from: float = 0.0, loop: bool = False,
             stop: threading.Event | None = None) -> int:
        """Publish from ``t_from`` [s] after the run's start at ``speed`` × real time, once or (``loop``)
        until ``stop``; returns the number of samples published."""
        stop = stop or threading.Event()
        tl, n = self.timeline, 0
        while not stop.is_set():
            i0 = tl.start_index(t_from)
            start_t, wall0, next_setup = tl.t0 + t_from, time.monotonic(), 0.0
            for s in tl.samples[i0:]:
                due = wall0 + (s.t - start_t) / speed
                if stop.wait(max(0.0, due - time.monotonic())):
                    return n
                if time.monotonic() >= next_setup:
                    self.publishers["setup"].put(self.setup)
                    next_setup = time.monotonic() + 1.0
                self._put(s)
                n += 1
                self.published += 1
            if not loop:
                break
        return n

    def _put(self, s) -> None:
        if s.key == "state":
            self.publishers["state"].put(s.msg, attachment=time.time_ns().to_bytes(8, "little", signed=True))
        else:
            self.publishers[s.key].put(s.msg, attachment=s.attachment)

    def close(self) -> None:
        for obj in [self._token, self._queryable, *self.publishers.values()]:
            try:
                obj.undeclare()
            except Exception:  # noqa: BLE001
                log.exception("undeclare failed")
