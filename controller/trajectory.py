"""Tip trajectories as data: time-stamped positions [m], optional orientations (unit quaternions).

Sampling interpolates linearly in position (velocity = the segment's slope, used as
feed-forward) and by slerp in orientation; before the first and after the last sample the
trajectory holds its end point with zero velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller import dq
from controller.platform import TIP_CIRCLE_PERIOD, TIP_CIRCLE_RADIUS, TIP_CIRCLE_Z

__all__ = ["Trajectory", "circle"]


@dataclass(frozen=True)
class Trajectory:
    """``t`` (N,) [s] strictly increasing, ``positions`` (N, 3) [m], ``orientations`` (N, 4) or None."""

    t: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray | None = None

    def __post_init__(self):
        t = np.asarray(self.t, dtype=np.float64)
        p = np.asarray(self.positions, dtype=np.float64)
        if t.ndim != 1 or t.size < 2:
            raise ValueError(f"t must have at least 2 samples, got shape {t.shape}")
        if p.shape != (t.size, 3):
            raise ValueError(f"positions must have shape ({t.size}, 3), got {p.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise ValueError("t and positions must be finite")
        if np.any(np.diff(t) <= 0):
            raise ValueError("t must be strictly increasing")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "positions", p)
        if self.orientations is not None:
            r = np.asarray(self.orientations, dtype=np.float64)
            if r.shape != (t.size, 4) or not np.all(np.isfinite(r)):
                raise ValueError(f"orientations must be finite with shape ({t.size}, 4), got {r.shape}")
            if np.any(np.abs(np.linalg.norm(r, axis=1) - 1) > 1e-6):
                raise ValueError("orientations must be unit quaternions (qw, qx, qy, qz)")
            object.__setattr__(self, "orientations", r)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def sample(self, time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(position (3,) [m], velocity (3,) [m/s], orientation (4,) or None) at ``time`` [s]."""
        t = self.t
        if time <= t[0]:
            return self.positions[0].copy(), np.zeros(3), None if self.orientations is None else self.orientations[0]
        if time >= t[-1]:
            return self.positions[-1].copy(), np.zeros(3), None if self.orientations is None else self.orientations[-1]
        k = int(np.searchsorted(t, time, side="right")) - 1
        s = (time - t[k]) / (t[k + 1] - t[k])
        p0, p1 = self.positions[k], self.positions[k + 1]
        vel = (p1 - p0) / (t[k + 1] - t[k])
        r = None
        if self.orientations is not None:
            r = _slerp(self.orientations[k], self.orientations[k + 1], s)
        return p0 + s * (p1 - p0), vel, r


def _slerp(r0, r1, s: float) -> np.ndarray:
    if r0 @ r1 < 0:
        r1 = -r1
    rel = dq.qmul(dq.qconj(r0), r1)
    ang = 2 * np.arctan2(np.linalg.norm(rel[1:]), rel[0])
    if ang < 1e-12:
        return r0.copy()
    axis = rel[1:] / np.linalg.norm(rel[1:])
    step = np.concatenate([[np.cos(s * ang / 2)], np.sin(s * ang / 2) * axis])
    return dq.qmul(r0, step)


def circle(radius: float = TIP_CIRCLE_RADIUS, period: float = TIP_CIRCLE_PERIOD, duration: float = 60.0,
           center=(0.0, 0.0, TIP_CIRCLE_Z), rate_hz: float = 100.0, phase: float = 0.0) -> Trajectory:
    """The paper's trajectory: tip on a horizontal circle of ``radius`` [m] with ``period`` [s]."""
    if not (radius > 0 and period > 0 and duration > 0 and rate_hz > 0):
        raise ValueError("radius, period, duration and rate_hz must be > 0")
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate_hz)
    w = 2 * np.pi / period
    c = np.asarray(center, dtype=np.float64)
    p = np.stack([c[0] + radius * np.cos(w * t + phase), c[1] + radius * np.sin(w * t + phase),
                  np.full_like(t, c[2])], axis=1)
    return Trajectory(t, p)
