"""The 3D scene of a run as ``foxglove.SceneUpdate``: both branches' links, the work stage, the
FoV cone and focus band on the camera, the estimated model as a ghost over the true one (sim), and
the drill tip's recent path. Sizes [m]; link lines join the frame origins of
:mod:`controller.foxglove.frames` (world frame)."""

from __future__ import annotations

import functools
import math

import numpy as np
from foxglove.messages import (
    Color,
    CylinderPrimitive,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Vector3,
)

from controller.foxglove.convert import timestamp
from controller.foxglove.frames import N_PER_BRANCH, WORLD, optical_frame
from controller.kinematics import dq
from controller.kinematics.camera import DEFAULT_VIEW, ViewLimits
from controller.kinematics.stage import STAGE_RADIUS, STAGE_TOP_Z

__all__ = ["scene_update", "BRANCH_COLORS"]

BRANCH_COLORS = ((0.27, 0.51, 0.78), (0.78, 0.47, 0.24))  # R1 (drill), R2 (camera): RGB in [0, 1]
STAGE_COLOR = (0.67, 0.67, 0.63, 1.0)  # RGBA in [0, 1]
CONE_COLOR = (1.0, 0.16, 0.16, 0.25)
BAND_COLOR = (0.2, 0.9, 0.3, 0.35)
PATH_COLOR = (0.9, 0.24, 0.78, 1.0)
LINK_THICKNESS = 0.012  # m
GHOST_ALPHA = 0.35


def _rgba(c, alpha: float = 1.0) -> Color:
    return Color(r=c[0], g=c[1], b=c[2], a=c[3] * alpha)


def _points(v) -> list[Point3]:
    return [Point3(x=x, y=y, z=z) for x, y, z in np.asarray(v, float).tolist()]


def _at(z: float) -> Pose:
    return Pose(position=Vector3(x=0.0, y=0.0, z=z), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))


def _origins(frames: np.ndarray) -> np.ndarray:
    """Frame origins [m] (20, 3) of vec8 poses (20, 8)."""
    return dq.vec3(dq.translation(frames))


def _links(stamp, model: str, frames: np.ndarray, alpha: float) -> SceneEntity:
    o = _origins(frames)
    lines = []
    for b, (r, g, bl) in enumerate(BRANCH_COLORS):
        pts = o[b * N_PER_BRANCH:(b + 1) * N_PER_BRANCH]
        lines.append(LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=_at(0.0), thickness=LINK_THICKNESS,
                                   points=_points(pts), color=_rgba((r, g, bl, 1.0), alpha)))
    return SceneEntity(timestamp=stamp, frame_id=WORLD, id=f"{model}/links", lines=lines)


@functools.cache
def _camera_entities(model: str, alpha: float, view: ViewLimits) -> tuple[SceneEntity, SceneEntity]:
    """FoV cone (apex at the camera, half-angle θ_safe, to the far edge of the focus band) and the
    focus band (the slab |distance − focus| ≤ band) of ``view``, locked to the camera's optical frame
    (+z forward): the same at every time, so built once (stamp 0)."""
    stamp = timestamp(0.0)
    far = view.focus_distance + view.focus_band
    d_far = 2 * far * math.tan(view.theta_safe)
    cone = CylinderPrimitive(pose=_at(far / 2), size=Vector3(x=d_far, y=d_far, z=far), bottom_scale=0.0,
                             top_scale=1.0, color=_rgba(CONE_COLOR, alpha))
    d_band = 4 * view.focus_distance * math.tan(view.theta_safe)
    band = CylinderPrimitive(pose=_at(view.focus_distance), size=Vector3(x=d_band, y=d_band, z=2 * view.focus_band),
                             bottom_scale=1.0, top_scale=1.0,
                             color=_rgba(BAND_COLOR, alpha))
    frame = optical_frame(model)
    return (SceneEntity(timestamp=stamp, frame_id=frame, id=f"{model}/fov_cone", frame_locked=True, cylinders=[cone]),
            SceneEntity(timestamp=stamp, frame_id=frame, id=f"{model}/focus_band", frame_locked=True,
                        cylinders=[band]))


@functools.cache
def _stage(stage_radius: float, stage_top_z: float) -> SceneEntity:
    """The work stage, a cylinder on the world frame's z axis (the same at every time: built once)."""
    stage = CylinderPrimitive(pose=_at(stage_top_z / 2),
                              size=Vector3(x=2 * stage_radius, y=2 * stage_radius, z=stage_top_z),
                              bottom_scale=1.0, top_scale=1.0, color=_rgba(STAGE_COLOR))
    return SceneEntity(timestamp=timestamp(0.0), frame_id=WORLD, id="stage", cylinders=[stage])


def scene_update(t: float, frames_est, frames_true=None, path=(), stage_radius: float = STAGE_RADIUS,
                 stage_top_z: float = STAGE_TOP_Z, view: ViewLimits = DEFAULT_VIEW) -> SceneUpdate:
    """The scene at ``t`` [s] from the frame poses (20, 8) of the estimated and (sim) true model;
    ``path`` the drill tip's recent positions [m] (k, 3), world frame; the stage [m] and the camera's FoV cone
    and focus band (``view``) of the rig. With a true model the estimated one is drawn as a ghost (alpha
    :data:`GHOST_ALPHA`)."""
    stamp = timestamp(t)
    entities = [_stage(stage_radius, stage_top_z)]
    ghost = GHOST_ALPHA if frames_true is not None else 1.0
    for model, frames, alpha in (("true", frames_true, 1.0), ("est", frames_est, ghost)):
        if frames is not None:
            entities.append(_links(stamp, model, np.asarray(frames, float), alpha))
            entities += _camera_entities(model, alpha, view)
    if len(path) >= 2:
        entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id="tip_path", lines=[
            LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=_at(0.0), thickness=0.002,
                          points=_points(path), color=_rgba(PATH_COLOR))]))
    return SceneUpdate(entities=entities)
