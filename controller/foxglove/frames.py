"""The transform tree of a run as ``foxglove.FrameTransforms``.

Per model (``est``: the estimated model the controller acts on; ``true``: the simulator's, sim
only) one subtree under the world frame, each link a child of the one before::

    world ─ <m>/stage ─ <m>/r1/base ─ <m>/r1/link1 … <m>/r1/link8 ─ <m>/r1/drill_tip
                      └ <m>/r2/base ─ <m>/r2/link1 … <m>/r2/link8 ─ <m>/r2/camera ─ <m>/r2/camera_optical

``<m>/r2/camera`` is the paper's camera frame (optical axis −k); ``<m>/r2/camera_optical`` is it
turned π about x, so that +z is the optical axis (the frame Foxglove's camera model expects).
The stage frame is the world frame (the rotary stage's axis through the table origin, z up).
Input: the 20 frame poses of :class:`~controller.bus.messages.Frames` (world frame, vec8).
"""

from __future__ import annotations

import functools

import numpy as np
from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Vector3

from controller.foxglove.convert import relative, timestamp
from controller.kinematics import dq

__all__ = ["WORLD", "MODELS", "frame_names", "tip_frame", "optical_frame", "frame_transforms", "ROT_X_PI"]

WORLD = "world"
MODELS = ("est", "true")
N_PER_BRANCH = 10  # base, frames after joints 1..8, effector
ROT_X_PI = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # camera -> camera_optical (vec8)
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def frame_names(model: str) -> list[str]:
    """The 20 frame ids of one model, in the order of the Frames message."""
    out = []
    for branch, effector in (("r1", "drill_tip"), ("r2", "camera")):
        out += [f"{model}/{branch}/base", *(f"{model}/{branch}/link{i}" for i in range(1, 9)),
                f"{model}/{branch}/{effector}"]
    return out


def tip_frame(model: str = "est") -> str:
    return f"{model}/r1/drill_tip"


def optical_frame(model: str = "est") -> str:
    return f"{model}/r2/camera_optical"


@functools.cache
def _tree(model: str) -> tuple[tuple[tuple[str, str], ...], np.ndarray, np.ndarray]:
    """One model's edges (parent, child) and, per edge, the rows of parent and child pose in
    ``[identity, the 20 frames, ROT_X_PI]``: the tree's shape, built once per model."""
    names = frame_names(model)
    stage = f"{model}/stage"
    pairs, parent, child = [(WORLD, stage)], [0], [0]
    for b in range(2):
        i0 = b * N_PER_BRANCH
        pairs.append((stage, names[i0]))
        parent.append(0)
        child.append(i0 + 1)
        for i in range(i0 + 1, i0 + N_PER_BRANCH):
            pairs.append((names[i - 1], names[i]))
            parent.append(i)
            child.append(i + 1)
    pairs.append((names[-1], optical_frame(model)))
    parent.append(0)
    child.append(2 * N_PER_BRANCH + 1)
    return tuple(pairs), np.array(parent), np.array(child)


def _edges(model: str, frames: np.ndarray) -> tuple[tuple[tuple[str, str], ...], np.ndarray]:
    """(parent, child) names and the child-in-parent poses (k, 8) of one model's subtree, in one batch."""
    pairs, parent, child = _tree(model)
    poses = np.concatenate([IDENTITY[None], frames, ROT_X_PI[None]])
    return pairs, relative(poses[parent], poses[child])


def frame_transforms(t: float, frames_est, frames_true=None) -> FrameTransforms:
    """The whole tree at time ``t`` [s]: ``frames_est`` (20, 8) and, in sim, ``frames_true`` (20, 8)."""
    stamp = timestamp(t)
    out = []
    for model, frames in zip(MODELS, (frames_est, frames_true), strict=True):
        if frames is None:
            continue
        pairs, x = _edges(model, np.asarray(frames, float))
        rot, pos = x[:, :4].tolist(), dq.vec3(dq.translation(x)).tolist()
        for (parent, child), (w, qx, qy, qz), (px, py, pz) in zip(pairs, rot, pos, strict=True):
            out.append(FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                                      translation=Vector3(x=px, y=py, z=pz), rotation=Quaternion(x=qx, y=qy, z=qz, w=w)))
    return FrameTransforms(transforms=out)
