"""``GET /api/v1/config``: the wire facts the page draws and limits with, from their one home in the
controller packages (camera facts in :mod:`controller.kinematics.camera`, caps and workspace in
:mod:`controller.control.trajectory`, the teleop caps in :mod:`controller.runtime.commands`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from controller.bus.messages import FRAMES_HZ
from controller.control.trajectory import (
    MAX_TIP_ACCEL,
    MAX_TIP_ANGULAR_SPEED,
    MAX_TIP_SPEED,
    Trajectory,
    Workspace,
    circle,
    rig_circle,
)
from controller.kinematics.camera import DEFAULT_INTRINSICS, DEFAULT_VIEW
from controller.kinematics.stage import STAGE_RADIUS, STAGE_TOP_Z
from controller.runtime.commands import MAX_DRILL_TILT_DEG, MAX_TELEOP_ANGULAR, MAX_TELEOP_SPEED


def console_camera(rig=None):
    """The camera the console draws over, ``(Intrinsics, ViewLimits)``: the ``[camera]`` table of the
    rig file ``rig`` (its camera_info's K, size and lens, its real FoV, θ_safe and focus band) or the paper's
    (:data:`~controller.kinematics.camera.DEFAULT_INTRINSICS`, :data:`~controller.kinematics.camera.DEFAULT_VIEW`).

    Only that table is read (:func:`~controller.rig.camera_view.read_camera_view`, the rig loader's own
    readers): the whole rig (robots, chains) is the controller's, and loading it would bring the kinematics
    (numba) into the console.

    Raises:
        RigFileError: the file, its ``[camera]`` keys or its camera_info do not read (one line).
    """
    if rig is None:
        return DEFAULT_INTRINSICS, DEFAULT_VIEW
    from controller.rig.camera_view import read_camera_view

    return read_camera_view(rig)


@dataclass(frozen=True)
class WorkArea:
    """Where the console lets the tip go: the ``workspace`` uploads are checked against, the experiment's
    ``circle`` (the "paper circle" upload) and its ``circle_name``, and the ``stage`` (radius, top z) [m] its
    3D view draws."""

    workspace: Workspace
    circle: Trajectory
    stage: tuple[float, float]
    circle_name: str = "the paper's circle"


def console_work_area(rig=None) -> WorkArea:
    """The :class:`WorkArea` of the rig file ``rig`` (its ``[stage]`` and ``[workspace]``, read by the rig
    loader's own :func:`~controller.rig.work_area.read_work_area`; without a ``[workspace]`` the paper's
    workspace and circle, as the controller uses) or the paper's.

    Raises:
        RigFileError: the file or those tables do not read (one line).
    """
    if rig is None:
        return WorkArea(Workspace(), circle(), (STAGE_RADIUS, STAGE_TOP_Z))
    from controller.rig.work_area import read_work_area

    stage, ws = read_work_area(rig)
    return WorkArea(Workspace.from_rig(ws), rig_circle(ws), (stage.radius_m, stage.top_z_m),
                    "the paper's circle" if ws is None else "the rig's circle")


def wire_config(rate_hz: float | None = None, camera=(DEFAULT_INTRINSICS, DEFAULT_VIEW),
                workspace: Workspace | None = None) -> dict:
    """The page's constants (see :class:`server.schemas.ConfigOut`); ``rate_hz`` the controller's loop
    rate when known (measured from its ``state`` period), else None; ``camera`` ``(Intrinsics, ViewLimits)``
    (:func:`console_camera`); ``workspace`` the tip workspace (:func:`console_work_area`; None: the paper's)."""
    from server.overlays import lens_overlay

    K, view = camera
    return {
        "theta_safe_deg": view.theta_safe_deg,
        "image": {"width": K.width, "height": K.height},
        "focal_length_px": {"fx": float(K.fx), "fy": float(K.fy)},
        "real_fov": {"width": K.fov_width, "height": K.fov_height},
        "focus_distance_m": view.focus_distance,
        "focus_band_m": view.focus_band,
        "max_speed_m_s": MAX_TIP_SPEED,
        "max_accel_m_s2": MAX_TIP_ACCEL,
        "max_teleop_speed_m_s": MAX_TELEOP_SPEED,
        "max_teleop_angular_rad_s": MAX_TELEOP_ANGULAR,
        "max_drill_tilt_deg": MAX_DRILL_TILT_DEG,
        "workspace": {**asdict(workspace or Workspace()), "frame": "world"},
        "frames_hz": FRAMES_HZ,
        "rate_hz": rate_hz,
        "lens_overlay": lens_overlay(K, view.theta_safe),
    }


def workspace_info(tip_position: list[float] | None, workspace: Workspace | None = None) -> dict:
    """``GET /api/v1/workspace``: where trajectories may go and how fast (see :class:`server.schemas.WorkspaceInfo`).

    ``tip_position`` the current estimated tip [m] (world) from the latest state, None if unseen;
    ``workspace`` the rig's (:func:`console_work_area`; None: the paper's).
    """
    ws = workspace or Workspace()
    inside = None
    if tip_position is not None:
        import numpy as np

        inside = bool(np.allclose(ws.clamp(tip_position), tip_position))
    return {**asdict(ws), "frame": "world", "frames": ["world", "tip"],
            "max_speed_m_s": MAX_TIP_SPEED, "max_accel_m_s2": MAX_TIP_ACCEL,
            "max_angular_speed_rad_s": MAX_TIP_ANGULAR_SPEED, "max_teleop_speed_m_s": MAX_TELEOP_SPEED,
            "tip_position": tip_position, "tip_inside": inside}
