"""Uploaded trajectories: parse (JSON or CSV ``t,x,y,z[,qw,qx,qy,qz]``), validate with the
controller's own rules (:func:`controller.runtime.commands.in_world`: finite, ≤ 100 000 points,
strictly increasing ``t``, workspace cylinder, tip speed and acceleration caps of
:mod:`controller.control.trajectory`), keep them under an id, and build a preview. Nothing here
talks to the controller.

Frames (:func:`controller.runtime.commands.trajectory_frame`): ``world`` (default) or ``tip``
(positions relative to the current estimated tip; ``?frame=tip``, a JSON ``"frame": "tip"`` or a
CSV line ``# frame: tip``). A tip-relative upload is checked and previewed anchored at the tip
of the moment; it is kept relative and sent with ``frame: "tip"``, so the controller anchors it
again at the tip it has when Start arrives (and checks it there again).
"""

from __future__ import annotations

import math
import threading
import uuid
from typing import NamedTuple

import numpy as np

from controller.bus.fields import ValidationError
from controller.control.trajectory import MAX_POINTS, Trajectory, Workspace
from controller.runtime.commands import in_world, trajectory_frame

PREVIEW_POINTS = 200


def _float(x, name: str) -> float:
    """A JSON number as float; bools, strings and integers beyond float range raise naming ``name``."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ValidationError(name, f"must be a number, got {type(x).__name__}")
    try:
        return float(x)
    except OverflowError:
        raise ValidationError(name, "must be a finite number (integer too large for a float)") from None


def _rows(obj, name: str, n: int, width: int) -> np.ndarray:
    if not isinstance(obj, list) or len(obj) != n:
        raise ValidationError(
            name,
            f"must be an array of {n} rows (one per t), got "
            f"{len(obj) if isinstance(obj, list) else type(obj).__name__}",
        )
    out = np.empty((n, width))
    for i, r in enumerate(obj):
        if not isinstance(r, list) or len(r) != width:
            raise ValidationError(f"{name}[{i}]", f"must be an array of {width} numbers")
        out[i] = [_float(x, f"{name}[{i}][{j}]") for j, x in enumerate(r)]
    return out


class Upload(NamedTuple):
    """An accepted upload: ``trajectory`` as uploaded (relative for ``frame = "tip"``), its ``frame``,
    ``world``, the validated world-frame trajectory it is at the moment of upload, and for ``tip``
    the ``anchor`` (3,) [m] it was checked at."""

    trajectory: Trajectory
    frame: str
    world: Trajectory
    anchor: np.ndarray | None = None


def even_indices(n: int, k: int = PREVIEW_POINTS) -> np.ndarray:
    """At most ``k`` indices spread evenly over ``0 … n-1``, both ends included."""
    return np.unique(np.linspace(0, n - 1, min(n, k)).round().astype(int))


def _frame(frame: str | None, d: dict) -> str:
    """The ``frame`` query parameter, else the body's own (JSON field or CSV line); both must agree."""
    own = trajectory_frame(d)
    if frame is None:
        return own
    given = trajectory_frame({"frame": frame.strip().lower()})
    said = "frame" in d or own != "world"  # the body named a frame itself (a CSV can only say "tip")
    if said and own != given:
        raise ValidationError("frame", f"query parameter says {given!r}, the upload itself says {own!r}")
    return given


def from_json(d, frame: str | None = None, tip=None, workspace: Workspace | None = None) -> Upload:
    """``{"t": [...] (N,) [s], "position": [[x, y, z], ...] (N, 3) [m], "orientation": optional (N, 4),
    "frame": optional "world" | "tip"}``; ``tip`` (3,) [m] the current estimated tip (or None);
    ``workspace`` the rig's (None: the paper's)."""
    if not isinstance(d, dict):
        raise ValidationError("body", f"must be a JSON object, got {type(d).__name__}")
    unknown = set(d) - {"t", "position", "orientation", "name", "frame"}
    if unknown:
        raise ValidationError(sorted(unknown)[0], "unknown field; expected t, position, orientation, name, frame")
    t = d.get("t")
    if not isinstance(t, list):
        raise ValidationError("t", "required array of times [s] is missing")
    if len(t) == 0:
        raise ValidationError("t", "trajectory has no points (need >= 1)")
    if len(t) > MAX_POINTS:
        raise ValidationError("t", f"{len(t)} points exceed the limit of {MAX_POINTS}")
    times = np.array([_float(x, f"t[{i}]") for i, x in enumerate(t)])
    pos = _rows(d.get("position"), "position", len(t), 3)
    ori = d.get("orientation")
    ori = None if ori is None else _rows(ori, "orientation", len(t), 4)
    return _accept(Trajectory(times, pos, ori), _frame(frame, d), tip, workspace)


def from_csv(text: str, frame: str | None = None, tip=None, workspace: Workspace | None = None) -> Upload:
    """CSV text ``t,x,y,z[,qw,qx,qy,qz]`` with an optional header row starting with ``t`` and optional
    ``#`` lines (``# frame: tip``); ``tip`` (3,) [m] the current estimated tip (or None); ``workspace`` as
    in :func:`from_json`."""
    lines = text.count("\n") + 1
    if lines > MAX_POINTS + 2 + 5:  # cheap pre-check before parsing a huge upload
        raise ValidationError("t", f"about {lines} rows exceed the limit of {MAX_POINTS} points")
    return _accept(Trajectory.from_csv(text), _frame(frame, {"csv": text}), tip, workspace)


def _accept(traj: Trajectory, frame: str, tip, workspace: Workspace | None) -> Upload:
    tip = None if tip is None else np.asarray(tip, dtype=float)
    world = in_world(traj, frame, tip, workspace or Workspace())
    if frame == "world":
        return Upload(world, frame, world)  # (orientations normalised)
    if traj.orientation is not None:
        traj.orientation = world.orientation
    return Upload(traj, frame, world, tip)


def preview(traj: Trajectory, frame: str = "world", anchor=None) -> dict:
    """Summary + ≤ 200 evenly spaced points for drawing (positions [m], times [s]) of the world-frame
    ``traj``; ``frame`` it was uploaded in and, for ``tip``, the ``anchor`` (3,) [m] it was checked at."""
    n = len(traj)
    idx = even_indices(n)
    p = traj.position
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(traj.t) if n > 1 else np.zeros(1)
    return {
        "points": n,
        "duration_s": traj.duration,
        "t0_s": traj.t0,
        "has_orientation": traj.orientation is not None,
        "bbox_min_m": p.min(axis=0).tolist(),
        "bbox_max_m": p.max(axis=0).tolist(),
        "max_speed_m_s": float(v.max()) if v.size else 0.0,
        "path_length_m": float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if n > 1 else 0.0,
        "t": traj.t[idx].tolist(),
        "position": p[idx].tolist(),
        "frame": frame,
        "anchor_m": None if anchor is None else np.asarray(anchor, dtype=float).round(6).tolist(),
    }


class TrajectoryStore:
    """Validated trajectories by id (newest ``max_items`` kept), thread-safe."""

    def __init__(self, max_items: int = 32):
        self._lock, self._items, self.max_items = threading.Lock(), {}, max_items

    def add(self, up: Upload, name: str, owner: str) -> dict:
        """Keep ``up`` under a new id."""
        tid = uuid.uuid4().hex[:12]
        entry = {"id": tid, "name": name[:120], "owner": owner, "trajectory": up.trajectory, "frame": up.frame,
                 "preview": preview(up.world, up.frame, up.anchor)}
        with self._lock:
            self._items[tid] = entry
            while len(self._items) > self.max_items:
                self._items.pop(next(iter(self._items)))
        return entry

    def get(self, tid: str) -> dict | None:
        with self._lock:
            return self._items.get(tid)


def circle_csv(radius: float = 0.04, period: float = 30.0, center=(0.0, 0.0, 0.12), dt: float = 0.05) -> str:
    """The paper's circle (radius [m], period [s]) around the stage centre as CSV, one period."""
    rows = ["t,x,y,z"]
    for i in range(int(round(period / dt)) + 1):
        t = i * dt
        w = 2 * math.pi * t / period
        rows.append(
            f"{t:.4f},{center[0] + radius * math.cos(w):.9g},{center[1] + radius * math.sin(w):.9g},"
            f"{center[2]:.9g}"
        )
    return "\n".join(rows) + "\n"
