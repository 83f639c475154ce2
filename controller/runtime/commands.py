"""Operator commands: schemas, validation and the tip :class:`Trajectory`.

A command travels as a query on ``fovcam/<system>/cmd/<name>`` whose payload is a JSON object with
``schema = "fovcam.cmd.<name>"`` and ``version = 1``. :func:`parse_command` validates it completely
(before anything is queued, let alone moved) and raises :class:`ValidationError` naming the field and
the limit. Commands:

=================== =====================================================================
``load_trajectory`` ``t`` [s] (N,), ``position`` [m] (N, 3), optional ``orientation`` (N, 4)
                    unit quaternions (qw, qx, qy, qz); or ``csv`` text ``t,x,y,z[,qw,qx,qy,qz]``
``start``           start the loaded trajectory from its first point
``pause/resume``    hold the tip / continue the trajectory clock
``stop``            hold the tip, rewind the trajectory, close the run recording
``teleop``          ``linear`` [m/s] (3,), optional ``angular`` [rad/s] (3,), both in ``axes``
                    (``world`` | ``camera``); magnitudes capped. ``angular`` holds the drill
                    rates ``(tilt_x, tilt_y, spin)``: lean toward the axes' +x / +y, turn about
                    the drill axis (:mod:`controller.control.drill_teleop`)
``mode``            ``mode`` = ``kinematic`` | ``adaptive``
``estop``           latch zero velocity; ``estop_reset`` releases it
``reset_estimate``  reset the parameter estimate to the nominal model
=================== =====================================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.bus.fields import ValidationError, number, string, vector
from controller.bus.messages import MODES, parse_object
from controller.control.drill_teleop import MAX_DRILL_TILT_DEG, drill_angular_velocity
from controller.control.trajectory import Trajectory, TrajectoryLimits, Workspace, validate_trajectory
from controller.kinematics import dq
from controller.kinematics.axes import drill_axis

MAX_COMMAND_BYTES = 16 * 1024 * 1024  # a command payload larger than this is rejected unparsed
MAX_TELEOP_SPEED = 0.01  # m/s, teleop linear velocity is clamped to this magnitude
MAX_TELEOP_ANGULAR = 0.2  # rad/s, teleop drill rates (tilt_x, tilt_y, spin) are clamped to this magnitude
COMMAND_NAMES = ("load_trajectory", "start", "pause", "resume", "stop", "teleop", "mode", "estop",
                 "estop_reset", "reset_estimate")


# ------------------------------------------------------------------ command objects
@dataclass(frozen=True)
class Command:
    """A validated command: ``name`` plus its parsed arguments."""

    name: str
    trajectory: Trajectory | None = None
    linear: np.ndarray | None = None  # teleop tip velocity [m/s], in ``axes``
    angular: np.ndarray | None = None  # teleop drill rates (tilt_x, tilt_y, spin) [rad/s], tilts toward ``axes``
    axes: str = "world"  # teleop: "world", or "camera" (image right = +x, image down = +y, +z toward the camera)
    mode: str | None = None
    notes: list[str] = field(default_factory=list)


def _clamp(v: np.ndarray, cap: float) -> tuple[np.ndarray, bool]:
    n = float(np.linalg.norm(v))
    return (v * (cap / n), True) if n > cap else (v, False)


FRAMES = ("world", "tip")
TELEOP_AXES = ("world", "camera")


def trajectory_frame(d: dict) -> str:
    """The trajectory's frame: the payload's ``frame`` field, or a CSV line ``# frame: tip``."""
    frame = d.get("frame")
    if frame is None and isinstance(d.get("csv"), str):
        for line in d["csv"].splitlines()[:5]:
            key, _, value = line.lstrip("# ").partition(":")
            if line.lstrip().startswith("#") and key.strip().lower() == "frame":
                frame = value.strip().lower()
    frame = "world" if frame is None else frame
    if frame not in FRAMES:
        raise ValidationError("frame", f"must be one of {list(FRAMES)}, got {frame!r}")
    return frame


def in_world(traj: Trajectory, frame: str, tip: np.ndarray | None, workspace: Workspace = Workspace(),
             limits: TrajectoryLimits = TrajectoryLimits()) -> Trajectory:
    """``traj`` moved into the world frame and validated (a new trajectory; ``traj`` is kept).

    ``frame = "tip"``: positions [m] are relative to ``tip`` (3,) [m], the current estimated tip; a
    refusal then says where the tip was. ``"world"``: validated as it is.
    """
    if frame == "world":
        return validate_trajectory(Trajectory(traj.t, traj.position, traj.orientation), workspace, limits)
    if tip is None:
        raise ValidationError("frame", "tip-relative trajectory refused: the tip position is not known yet")
    moved = Trajectory(traj.t, traj.position + np.asarray(tip, dtype=float), traj.orientation)
    try:
        return validate_trajectory(moved, workspace, limits)
    except ValidationError as e:
        raise ValidationError(e.field, f"{e.reason} (tip-relative: the tip is at "
                                       f"{np.round(np.asarray(tip, dtype=float), 4).tolist()} m)") from None


def parse_command(name: str, payload: bytes | str | dict, workspace: Workspace = Workspace(),
                  limits: TrajectoryLimits = TrajectoryLimits(), tip: np.ndarray | None = None) -> Command:
    """Validate one command completely; raises :class:`ValidationError` (field, limit).

    ``tip`` (3,) [m] the current estimated tip (world frame): a trajectory in ``frame = "tip"`` has
    its positions relative to it and is moved into the world frame before every check.
    """
    if name not in COMMAND_NAMES:
        raise ValidationError("command", f"unknown command {name!r}; expected one of {list(COMMAND_NAMES)}")
    if isinstance(payload, (bytes, bytearray, str)) and len(payload) > MAX_COMMAND_BYTES:
        raise ValidationError("payload", f"{len(payload)} bytes exceed the limit of {MAX_COMMAND_BYTES} bytes")
    d = parse_object(payload, f"fovcam.cmd.{name}")
    if name == "load_trajectory":
        if "csv" in d and d["csv"] is not None:
            traj = Trajectory.from_csv(string(d, "csv", max_len=MAX_COMMAND_BYTES))
        else:
            t = vector(d, "t", None)
            pos = d.get("position")
            if not isinstance(pos, list) or len(pos) != len(t):
                raise ValidationError("position", f"must be an array of {len(t)} [x, y, z] rows")
            if len(t) > limits.max_points:
                raise ValidationError("t", f"{len(t)} points exceed the limit of {limits.max_points}")
            p = np.array([vector({"position": r}, "position", 3) if isinstance(r, list)
                          else _bad_row("position", i) for i, r in enumerate(pos)])
            ori = d.get("orientation")
            o = None
            if ori is not None:
                if not isinstance(ori, list) or len(ori) != len(t):
                    raise ValidationError("orientation", f"must be an array of {len(t)} [qw, qx, qy, qz] rows")
                o = np.array([vector({"orientation": r}, "orientation", 4) if isinstance(r, list)
                              else _bad_row("orientation", i) for i, r in enumerate(ori)])
            traj = Trajectory(t, p, o)
        return Command(name, trajectory=in_world(traj, trajectory_frame(d), tip, workspace, limits))
    if name == "teleop":
        lin = np.array(vector(d, "linear", 3))
        ang = vector(d, "angular", 3, optional=True)
        ang = np.zeros(3) if ang is None else np.array(ang)
        notes = []
        lin, c1 = _clamp(lin, MAX_TELEOP_SPEED)
        ang, c2 = _clamp(ang, MAX_TELEOP_ANGULAR)
        if c1:
            notes.append(f"linear clamped to {MAX_TELEOP_SPEED} m/s")
        if c2:
            notes.append(f"angular clamped to {MAX_TELEOP_ANGULAR} rad/s")
        axes = string(d, "axes", choices=TELEOP_AXES, optional=True) or "world"
        return Command(name, linear=lin, angular=ang, axes=axes, notes=notes)
    if name == "mode":
        return Command(name, mode=string(d, "mode", choices=MODES))
    return Command(name)


def _bad_row(name: str, i: int):
    raise ValidationError(f"{name}[{i}]", "must be an array of numbers")


def world_twist(cmd: Command, camera_pose: np.ndarray | None, drill_rotation: np.ndarray | None) -> np.ndarray:
    """A teleop command as ``(v, ω)`` (6,) [m/s, rad/s] in the world frame.

    ``camera`` axes turn by the rotation of ``camera_pose`` (8,) (the estimated camera pose of the
    last tick: what the operator sees in the image); the drill rates become an angular velocity
    about the axis of ``drill_rotation`` (4,) (:func:`~controller.control.drill_teleop.drill_angular_velocity`).
    An unknown pose gives zeros for what needs it (such commands are refused before they get here).
    """
    if cmd.axes == "world":
        frame_R = np.eye(3)
    elif camera_pose is None:
        return np.zeros(6)
    else:
        frame_R = dq.rotation_matrix(dq.rotation(camera_pose))
    w = np.zeros(3)
    if cmd.angular is not None and np.any(cmd.angular) and drill_rotation is not None:
        w = drill_angular_velocity(cmd.angular, frame_R, drill_axis(drill_rotation))
    return np.concatenate([frame_R @ cmd.linear, w])


def payload(name: str, **fields) -> dict:
    """Build a command payload, e.g. ``payload("mode", mode="adaptive")``."""
    return {"schema": f"fovcam.cmd.{name}", "version": 1, **fields}


__all__ = ["COMMAND_NAMES", "MAX_DRILL_TILT_DEG", "MAX_TELEOP_ANGULAR", "MAX_TELEOP_SPEED", "FRAMES", "TELEOP_AXES",
           "Command", "in_world", "number", "parse_command", "payload", "trajectory_frame", "world_twist"]
