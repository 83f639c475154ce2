"""The tip trajectory, its caps and the reachable workspace (world frame, SI units).

:class:`Trajectory` (time-stamped tip positions with optional orientations), :func:`circle` (the
paper's), :class:`Workspace` (the reachable cylinder), :class:`TrajectoryLimits` (point count,
speed and acceleration caps) and :func:`validate_trajectory`, which checks a trajectory against all
of them and raises :class:`~controller.bus.fields.ValidationError` naming the field and the limit.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from controller.bus.fields import ValidationError

MAX_POINTS = 100_000
MAX_TIP_SPEED = 0.02  # m/s, finite-difference check on the trajectory
MAX_TIP_ACCEL = 0.05  # m/s², finite-difference check on the trajectory
MAX_TIP_ANGULAR_SPEED = 0.2  # rad/s, the drill's rotation between samples (and every rotation the task makes)
QUAT_TOL = 1e-4  # |‖q‖ − 1| allowed for orientations (normalised after the check)


@dataclass(frozen=True)
class Workspace:
    """Reachable tip workspace: a vertical cylinder around the stage centre (world frame, metres).

    Defaults: the tip stays within ``radius_m = 0.08`` of ``center_xy = (0, 0)`` in x, y and at
    ``z_min_m = 0.10 <= z <= z_max_m = 0.20``.
    """

    center_xy: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.08
    z_min_m: float = 0.10
    z_max_m: float = 0.20

    @classmethod
    def from_rig(cls, ws) -> Workspace:
        """The workspace of a rig file's ``[workspace]`` (a :class:`~controller.rig.work_area.WorkspaceSpec`;
        None, a rig without one: the paper's)."""
        return cls() if ws is None else cls(tuple(ws.center_xy_m), ws.radius_m, ws.z_min_m, ws.z_max_m)

    def clamp(self, p: np.ndarray) -> np.ndarray:
        """The point of the workspace closest to ``p`` (3,) [m] (``p`` itself when inside)."""
        p = np.array(p, dtype=float)
        c = np.asarray(self.center_xy, dtype=float)
        r = float(np.hypot(*(p[:2] - c)))
        if r > self.radius_m:
            p[:2] = c + (p[:2] - c) * (self.radius_m / r)
        p[2] = min(max(p[2], self.z_min_m), self.z_max_m)
        return p

    def check(self, p: np.ndarray, name: str = "position") -> None:
        """Raise ``ValidationError`` for the first point of ``p`` (N, 3) outside the workspace."""
        p = np.atleast_2d(p)
        r = np.hypot(p[:, 0] - self.center_xy[0], p[:, 1] - self.center_xy[1])
        bad = np.flatnonzero(r > self.radius_m)
        if bad.size:
            i = int(bad[0])
            raise ValidationError(f"{name}[{i}]", f"radial distance {r[i]:.4f} m from stage centre "
                                                  f"{self.center_xy} exceeds workspace radius {self.radius_m} m")
        bad = np.flatnonzero((p[:, 2] < self.z_min_m) | (p[:, 2] > self.z_max_m))
        if bad.size:
            i = int(bad[0])
            raise ValidationError(f"{name}[{i}].z", f"z = {p[i, 2]:.4f} m outside workspace "
                                                    f"[{self.z_min_m}, {self.z_max_m}] m")


@dataclass(frozen=True)
class TrajectoryLimits:
    """Caps checked on every loaded trajectory: points, tip speed [m/s], tip acceleration [m/s²], drill
    angular speed [rad/s]."""

    max_points: int = MAX_POINTS
    max_speed: float = MAX_TIP_SPEED
    max_accel: float = MAX_TIP_ACCEL
    max_angular_speed: float = MAX_TIP_ANGULAR_SPEED


class Trajectory:
    """Time-stamped tip positions [m] with optional unit orientations (qw, qx, qy, qz).

    Position is linearly interpolated, orientation slerped; before the first / after the last
    sample the end point holds. Use :func:`validate_trajectory` (or :meth:`validated`) before
    moving anything.
    """

    def __init__(self, t, position, orientation=None):
        self.t = np.asarray(t, dtype=float).reshape(-1)
        self.position = np.asarray(position, dtype=float).reshape(-1, 3)
        self.orientation = None if orientation is None else np.asarray(orientation, dtype=float).reshape(-1, 4)
        self._t_list = self.t.tolist()
        if self.position.shape[0] != self.t.size:
            raise ValidationError("position", f"has {self.position.shape[0]} rows, t has {self.t.size}")
        if self.orientation is not None and self.orientation.shape[0] != self.t.size:
            raise ValidationError("orientation", f"has {self.orientation.shape[0]} rows, t has {self.t.size}")

    def __len__(self) -> int:
        return self.t.size

    @property
    def t0(self) -> float:
        return float(self.t[0])

    @property
    def duration(self) -> float:
        """End time minus start time [s]."""
        return float(self.t[-1] - self.t[0])

    def _segment(self, t: float) -> tuple[int, float]:
        t_s = self._t_list
        if t <= t_s[0] or len(t_s) == 1:
            return 0, 0.0
        if t >= t_s[-1]:
            return len(t_s) - 2, 1.0
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        return i, (t - t_s[i]) / (t_s[i + 1] - t_s[i])

    def position_at(self, t: float) -> np.ndarray:
        """Tip position [m] (3,) at time ``t`` [s] (same clock as ``self.t``)."""
        if len(self) == 1:
            return self.position[0].copy()
        i, s = self._segment(t)
        return (1 - s) * self.position[i] + s * self.position[i + 1]

    def velocity_at(self, t: float) -> np.ndarray:
        """Tip velocity [m/s] (3,) at ``t``: the current segment's slope, zero outside the samples."""
        if len(self) == 1 or t < self.t[0] or t >= self.t[-1]:
            return np.zeros(3)
        i, _ = self._segment(t)
        return (self.position[i + 1] - self.position[i]) / (self.t[i + 1] - self.t[i])

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(position [m], velocity [m/s] (feed-forward), orientation or None) at ``t`` [s]."""
        if len(self) == 1:
            return self.position_at(t), self.velocity_at(t), self.orientation_at(t)
        i, s = self._segment(t)
        p0, p1 = self.position[i], self.position[i + 1]
        inside = self._t_list[0] <= t < self._t_list[-1]
        v = (p1 - p0) / (self._t_list[i + 1] - self._t_list[i]) if inside else np.zeros(3)
        r = None if self.orientation is None else slerp(self.orientation[i], self.orientation[i + 1], s)
        return (1 - s) * p0 + s * p1, v, r

    def orientation_at(self, t: float) -> np.ndarray | None:
        """Unit quaternion (qw, qx, qy, qz) at ``t`` by slerp, or None without orientations."""
        if self.orientation is None:
            return None
        if len(self) == 1:
            return self.orientation[0].copy()
        i, s = self._segment(t)
        return slerp(self.orientation[i], self.orientation[i + 1], s)

    def to_payload(self) -> dict:
        d = {"schema": "fovcam.cmd.load_trajectory", "version": 1, "t": self.t.tolist(),
             "position": self.position.tolist()}
        if self.orientation is not None:
            d["orientation"] = self.orientation.tolist()
        return d

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["t", "x", "y", "z"] + (["qw", "qx", "qy", "qz"] if self.orientation is not None else []))
        for i in range(len(self)):
            row = [self.t[i], *self.position[i]]
            if self.orientation is not None:
                row += list(self.orientation[i])
            w.writerow([f"{x:.9g}" for x in row])
        return buf.getvalue()

    @classmethod
    def from_csv(cls, text: str) -> Trajectory:
        """Parse ``t,x,y,z[,qw,qx,qy,qz]`` rows (an optional header line starting with ``t``)."""
        try:
            rows = [r for r in csv.reader(io.StringIO(text, newline="")) if r and any(c.strip() for c in r)]
        except csv.Error as e:  # e.g. a NUL byte or an unbalanced quote
            raise ValidationError("csv", f"not parseable as CSV ({e})") from None
        rows = [r for r in rows if not r[0].lstrip().startswith("#")]  # comment lines (e.g. "# frame: tip")
        if rows and rows[0][0].strip().lower() == "t":
            rows = rows[1:]
        if not rows:
            raise ValidationError("csv", "no data rows")
        width = len(rows[0])
        if width not in (4, 8):
            raise ValidationError("csv", f"rows must have 4 (t,x,y,z) or 8 columns, got {width}")
        data = np.empty((len(rows), width))
        for i, r in enumerate(rows):
            if len(r) != width:
                raise ValidationError(f"csv[{i}]", f"has {len(r)} columns, expected {width}")
            try:
                data[i] = [float(c) for c in r]
            except ValueError:
                raise ValidationError(f"csv[{i}]", f"not numeric: {r}") from None
        return cls(data[:, 0], data[:, 1:4], data[:, 4:8] if width == 8 else None)


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions, shortest arc, ``s`` in [0, 1]."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + s * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(np.clip(d, -1.0, 1.0))
    return (np.sin((1 - s) * th) * q0 + np.sin(s * th) * q1) / np.sin(th)


CIRCLE_CENTER = (0.0, 0.0, 0.12)  # = platform.TIP_CIRCLE_Z: the paper's circle, 2 cm above the holder


def circle(radius: float = 0.04, period: float = 30.0, center=CIRCLE_CENTER, duration: float | None = None,
           dt: float = 0.02) -> Trajectory:
    """The paper's R1 tip trajectory: a horizontal circle of ``radius`` [m], ``period`` [s].

    Starts at ``center + (radius, 0, 0)`` at t = 0 and runs ``duration`` [s] (default one period),
    sampled every ``dt`` [s]. Speed 2π r / T (8.4 mm/s by default), acceleration (2π/T)² r.
    """
    duration = period if duration is None else duration
    t = np.arange(0.0, duration + 0.5 * dt, dt)
    w = 2 * np.pi / period
    c = np.asarray(center, float)
    p = np.stack([c[0] + radius * np.cos(w * t), c[1] + radius * np.sin(w * t), np.full_like(t, c[2])], axis=1)
    return Trajectory(t, p)


def rig_circle(ws, duration: float | None = None) -> Trajectory:
    """The experiment's :func:`circle` in a rig file's ``[workspace]`` (a
    :class:`~controller.rig.work_area.WorkspaceSpec`): centre ``(*center_xy_m, circle_z_m)``, radius
    ``circle_radius_m`` [m], ``duration`` [s]; None (a rig without one): the paper's circle."""
    if ws is None:
        return circle(duration=duration)
    return circle(radius=ws.circle_radius_m, center=(*ws.center_xy_m, ws.circle_z_m), duration=duration)


def validate_trajectory(traj: Trajectory, workspace: Workspace = Workspace(),
                        limits: TrajectoryLimits = TrajectoryLimits()) -> Trajectory:
    """Check a trajectory against every limit; returns it (orientations normalised) or raises."""
    n = len(traj)
    if n < 1:
        raise ValidationError("t", "trajectory has no points")
    if n > limits.max_points:
        raise ValidationError("t", f"{n} points exceed the limit of {limits.max_points}")
    for name, arr in (("t", traj.t), ("position", traj.position), ("orientation", traj.orientation)):
        if arr is not None and not np.all(np.isfinite(arr)):
            i = int(np.flatnonzero(~np.isfinite(arr.reshape(n, -1)).all(axis=1))[0])
            raise ValidationError(f"{name}[{i}]", "must be finite (no NaN/inf)")
    dt = np.diff(traj.t)
    if dt.size and np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0]) + 1
        raise ValidationError(f"t[{i}]", f"time must be strictly increasing ({traj.t[i - 1]} then {traj.t[i]})")
    workspace.check(traj.position)
    if n >= 2:
        v = np.diff(traj.position, axis=0) / dt[:, None]
        speed = np.linalg.norm(v, axis=1)
        if np.any(speed > limits.max_speed * (1 + 1e-9)):
            i = int(np.argmax(speed > limits.max_speed * (1 + 1e-9)))
            raise ValidationError(f"position[{i + 1}]", f"tip speed {speed[i]:.4f} m/s exceeds "
                                                        f"{limits.max_speed} m/s")
    if n >= 3:
        acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / (0.5 * (dt[1:] + dt[:-1]))
        if np.any(acc > limits.max_accel * (1 + 1e-9)):
            i = int(np.argmax(acc > limits.max_accel * (1 + 1e-9)))
            raise ValidationError(f"position[{i + 1}]", f"tip acceleration {acc[i]:.4f} m/s² exceeds "
                                                        f"{limits.max_accel} m/s²")
    if traj.orientation is not None:
        norms = np.linalg.norm(traj.orientation, axis=1)
        bad = np.flatnonzero(np.abs(norms - 1) > QUAT_TOL)
        if bad.size:
            i = int(bad[0])
            raise ValidationError(f"orientation[{i}]", f"quaternion norm {norms[i]:.6f} is not 1 "
                                                       f"(tolerance {QUAT_TOL})")
        traj.orientation = traj.orientation / norms[:, None]
        if n >= 2:
            dots = np.abs(np.sum(traj.orientation[1:] * traj.orientation[:-1], axis=1))
            w = 2 * np.arccos(np.clip(dots, -1.0, 1.0)) / dt
            if np.any(w > limits.max_angular_speed * (1 + 1e-9)):
                i = int(np.argmax(w > limits.max_angular_speed * (1 + 1e-9)))
                raise ValidationError(f"orientation[{i + 1}]", f"drill angular speed {w[i]:.4f} rad/s exceeds "
                                                               f"{limits.max_angular_speed} rad/s")
    return traj


__all__ = ["MAX_POINTS", "MAX_TIP_ACCEL", "MAX_TIP_ANGULAR_SPEED", "MAX_TIP_SPEED", "QUAT_TOL", "Trajectory", "TrajectoryLimits",
           "Workspace", "circle", "slerp", "validate_trajectory"]
