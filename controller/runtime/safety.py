"""Safety supervisor: everything between the core's q̇ and the driver (docs/architecture.md, "One tick").

Applied every tick, in this order, by :meth:`Supervisor.filter`:

1. e-stop latched -> zero (until :meth:`reset_estop`);
2. core status not ``"ok"``, an exception, a wrong shape or any non-finite element -> zero and a
   ``fault`` event (on the transition into the fault; each bad tick is counted in ``qp_failures``);
3. velocity limits: the whole vector is scaled by one factor so every ``|q̇_i| <= q̇_max_i``
   (direction preserved);
4. joint limits: a joint at/inside ``margin`` of a limit and moving towards it stops, and a step
   that would cross a limit within ``dt`` is shortened to land on it.

The teleop deadman and the measurement gate live here too; times are seconds on the loop clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.kinematics.camera import DEFAULT_INTRINSICS, Intrinsics, in_image

DEADMAN_S = 0.100  # no teleop message for this long -> zero teleop velocity
STALE_MEASUREMENT_S = 0.25  # a tracker result older than this is not used for adaptation
MIN_CONFIDENCE = 0.5  # tracker confidence below this pauses adaptation


@dataclass
class SupervisorEvent:
    level: str  # "info" | "warning" | "fault"
    kind: str
    message: str


@dataclass
class Supervisor:
    """Args: ``q_min``/``q_max`` (n,) joint limits, ``q_dot_max`` (n,) velocity limits, ``dt`` tick [s]."""

    q_min: np.ndarray
    q_max: np.ndarray
    q_dot_max: np.ndarray
    dt: float
    margin: float = 1e-3  # [rad or m]
    deadman_s: float = DEADMAN_S
    stale_measurement_s: float = STALE_MEASUREMENT_S
    min_confidence: float = MIN_CONFIDENCE
    estop: bool = False
    qp_failures: int = 0
    clamped: int = 0
    limit_stops: int = 0
    intrinsics: Intrinsics = DEFAULT_INTRINSICS  # the camera's: a tracked pixel must lie in its image
    adaptation_paused: dict[str, int] = field(default_factory=lambda: {"missing": 0, "stale": 0, "invisible": 0,
                                                                       "low_confidence": 0, "repeated": 0,
                                                                       "stalled": 0, "invalid": 0})
    _faulted: bool = False
    _teleop_v: np.ndarray | None = None
    _teleop_t: float = -np.inf
    _deadman_fired: bool = True
    _last_frame_t: float | None = None

    def __post_init__(self) -> None:
        self.q_min, self.q_max = np.asarray(self.q_min, float), np.asarray(self.q_max, float)
        self.q_dot_max = np.asarray(self.q_dot_max, float)
        n = self.q_dot_max.shape[0]
        if self.q_min.shape != (n,) or self.q_max.shape != (n,) or np.any(self.q_min > self.q_max):
            raise ValueError(f"q_min/q_max must be ({n},) with q_min <= q_max")
        if not np.all(self.q_dot_max > 0):
            raise ValueError("q_dot_max must be > 0 for every joint")
        self.n = n

    # -------------------------------------------------------------------- e-stop
    def trigger_estop(self) -> SupervisorEvent:
        self.estop = True
        self._teleop_v = None
        return SupervisorEvent("fault", "estop", "e-stop latched: zero velocity until estop_reset")

    def reset_estop(self) -> SupervisorEvent:
        self.estop = False
        return SupervisorEvent("info", "estop_reset", "e-stop released")

    # -------------------------------------------------------------------- teleop deadman
    def teleop(self, v: np.ndarray, now: float) -> None:
        """Record a teleop velocity received at ``now`` [s]: the tip's [m/s] (3,), or the tip's and the
        drill's angular velocity ``(v [m/s], ω [rad/s])`` (6,), world frame. An all-zero velocity is the
        operator's release (the console sends one when the keys come up): teleop ends at once, and
        without a deadman warning (the deadman is for lost messages, not for released keys)."""
        v = np.asarray(v, float)
        if not np.any(v):
            self.stop_teleop()
            return
        self._teleop_v, self._teleop_t, self._deadman_fired = v, now, False

    def stop_teleop(self) -> None:
        self._teleop_v, self._deadman_fired = None, True

    @property
    def teleop_active(self) -> bool:
        """A teleop velocity is held (its deadman has not fired yet)."""
        return self._teleop_v is not None

    def teleop_velocity(self, now: float) -> tuple[np.ndarray | None, SupervisorEvent | None]:
        """The live teleop velocity, or None; an event the first tick the deadman fires."""
        if self._teleop_v is None:
            return None, None
        if now - self._teleop_t > self.deadman_s:
            self._teleop_v = None
            ev = None
            if not self._deadman_fired:
                ev = SupervisorEvent("warning", "deadman", f"no teleop message for {self.deadman_s * 1e3:.0f} ms: "
                                                           "tip velocity zeroed")
            self._deadman_fired = True
            return None, ev
        return self._teleop_v, None

    # -------------------------------------------------------------------- measurement gate
    def gate_measurement(self, result, frame_t: float | None, now: float):
        """Return ``result`` if it is new, fresh, visible, valid and confident, else None (counted by reason).

        ``repeated``: the frame was seen already; ``stalled``: the same, and it is older than
        ``stale_measurement_s`` (the camera/tracker stopped delivering); ``invalid``: a non-finite
        pixel or one outside the image (a tracker returning garbage).
        """
        reason = None
        if result is None or frame_t is None:
            reason = "missing"
        elif self._last_frame_t is not None and frame_t <= self._last_frame_t:
            reason = "stalled" if now - frame_t > self.stale_measurement_s else "repeated"
        elif now - frame_t > self.stale_measurement_s:
            reason = "stale"
        elif not getattr(result, "visible", False):
            reason = "invisible"
        elif not _pixel_ok(result, self.intrinsics):
            reason = "invalid"
        elif not getattr(result, "confidence", 0.0) >= self.min_confidence:
            reason = "low_confidence"
        if reason is None:
            self._last_frame_t = frame_t
            return result
        if reason not in ("missing", "repeated", "stalled"):
            self._last_frame_t = frame_t
        self.adaptation_paused[reason] += 1
        return None

    @property
    def adaptation_paused_total(self) -> int:
        """Ticks with an unusable measurement: stale, stalled, invisible, invalid, low confidence."""
        p = self.adaptation_paused
        return p["stale"] + p["stalled"] + p["invisible"] + p["invalid"] + p["low_confidence"]

    # -------------------------------------------------------------------- output filter
    def filter(self, q: np.ndarray, q_dot, status: str = "ok", detail: str = "") -> tuple[np.ndarray, SupervisorEvent | None]:
        """The q̇ to send (always finite, shape (n,)) and an event on a fault transition (``detail``: why
        the core's step failed, added to the event's message)."""
        zero = np.zeros(self.n)
        if self.estop:
            return zero, None
        try:
            v = np.asarray(q_dot, dtype=float)
            bad = status != "ok" or v.shape != (self.n,) or not np.all(np.isfinite(v))
        except (TypeError, ValueError):
            bad = True
        if bad:
            self.qp_failures += 1
            ev = None
            if not self._faulted:
                what = (status if status != "ok" else "non-finite or malformed q_dot") + (f": {detail}" if detail else "")
                ev = SupervisorEvent("fault", "qp_failed", f"core output rejected ({what}): zero velocity")
            self._faulted = True
            return zero, ev
        ev = None
        if self._faulted:
            ev = SupervisorEvent("info", "qp_recovered", "core output valid again")
        self._faulted = False
        ratio = np.max(np.abs(v) / self.q_dot_max)
        if ratio > 1.0:
            v = v / ratio
            self.clamped += 1
        q = np.asarray(q, float)
        towards_max = (v > 0) & (q >= self.q_max - self.margin)
        towards_min = (v < 0) & (q <= self.q_min + self.margin)
        stop = towards_max | towards_min
        if np.any(stop):
            self.limit_stops += 1
            v = np.where(stop, 0.0, v)
        lo = np.minimum(0.0, (self.q_min - q) / self.dt)
        hi = np.maximum(0.0, (self.q_max - q) / self.dt)
        v = np.where(stop, 0.0, np.clip(v, lo, hi))
        return v, ev


def _pixel_ok(result, K: Intrinsics) -> bool:
    """A finite (u, v) [K's centre-adjusted px] inside the image of ``K`` (:func:`~controller.kinematics.camera.in_image`)."""
    try:
        u, v = float(result.u), float(result.v)
    except (AttributeError, TypeError, ValueError):
        return False
    return bool(np.isfinite(u) and np.isfinite(v) and in_image((u, v), K))
