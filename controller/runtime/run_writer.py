"""One tick of a run to its MCAP channels: the one writer of the live loop and of ``fovcam experiment``.

Both paths hand :func:`write_tick` what they know of the tick; it writes the same channels with
the same payloads (:mod:`controller.foxglove.channels`, through :mod:`controller.foxglove.view`),
so runs from the two paths can be compared. A row field a path cannot know is null, never missing.
The Foxglove messages are built on the recorder's thread (callables queued with copies of this
tick's arrays), not in the tick.
"""

from __future__ import annotations

import numpy as np

from controller.foxglove.view import (
    finite,
    joint_states,
    pose_in_frame,
    row,
    write_event,
    write_tracker,
    write_view,
)
from controller.runtime.recording import FOV_FIELDS, LOOP_FIELDS, PARAMS_FIELDS, POSE_EVERY

__all__ = ["write_tick", "write_event", "joint_states"]


def _list(x) -> list[float]:
    return x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]


def write_tick(rec, k: int, t: float, q, q_dot, fov: dict, *, tip_pose_est=None, tip_pose_true=None,
               camera_pose=None, tip=None, frame_t: float | None = None, a_hat=None, error: dict | None = None,
               loop: dict | None = None, frames_est=None, frames_true=None, tip_pixel_est=None) -> None:
    """Write tick ``k`` at time ``t`` [s] to ``rec`` (a :class:`~controller.runtime.recording.Recorder`).

    ``q``, ``q_dot`` (16,); ``fov`` the :data:`~controller.runtime.recording.FOV_FIELDS` this path
    knows (the rest are written as null); ``tip_pose_est``, ``tip_pose_true``, ``camera_pose`` unit
    dual quaternions (8,), written every ``POSE_EVERY`` ticks (a None or non-finite one is left out); ``tip`` a
    new tracker result (``u``, ``v``, ``confidence``, ``visible``) of frame time ``frame_t`` [s],
    drawn on the image with ``tip_pixel_est`` (u, v) [px], the estimated model's projection;
    ``a_hat`` (88,) only on the tick it changed, with its ``error`` per parameter kind (sim) or
    None; ``loop`` the loop's timing stats (:data:`~controller.runtime.recording.LOOP_FIELDS`) when
    due, or None; ``frames_est`` / ``frames_true`` (20, 8) the frame poses when refreshed (transform
    tree and scene), else None.
    """
    q, q_dot = np.array(q, float), np.array(q_dot, float)
    rec.write("/joint_states", t, lambda: joint_states(t, q, q_dot))
    rec.write("/fov_metrics", t, row(t, fov, FOV_FIELDS, "/fov_metrics"))
    if k % POSE_EVERY == 0:
        for topic, x in (("/tip/pose_est", tip_pose_est), ("/tip/pose_true", tip_pose_true),
                         ("/camera/pose", camera_pose)):
            x = finite(x)
            if x is not None:
                rec.write(topic, t, lambda x=x: pose_in_frame(t, x))
        tip_x = finite(tip_pose_true if tip_pose_true is not None else tip_pose_est)
        if tip_x is not None:
            from controller.kinematics import dq

            rec.view.tip_path.append(dq.vec3(dq.translation(tip_x)))
    if frames_est is not None:
        write_view(rec, t, frames_est, frames_true)
    if tip is not None:
        write_tracker(rec, t, tip.u, tip.v, tip.confidence, tip.visible, frame_t, tip_pixel_est)
    if a_hat is not None:
        r = row(t, {"error": error}, PARAMS_FIELDS, "/params")
        r["a_hat"] = _list(a_hat)
        rec.write("/params", t, r)
    if loop is not None:
        rec.write("/loop", t, row(t, loop, LOOP_FIELDS, "/loop"))
