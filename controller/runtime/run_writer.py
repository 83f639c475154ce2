"""One tick of a run to its MCAP channels: the one writer of the live loop and of ``fovcam experiment``.

Both paths hand :func:`write_tick` what they know of the tick; it writes the same channels with
the same payloads (:mod:`controller.foxglove.channels`), so runs from the two paths can be
compared. A row field a path cannot know is null, never missing. The Foxglove messages are built
on the recorder's thread (callables queued with copies of this tick's arrays), not in the tick.
"""

from __future__ import annotations

import math

import numpy as np

from controller.runtime.recording import FOV_FIELDS, LOOP_FIELDS, PARAMS_FIELDS, POSE_EVERY, TIP_FIELDS

__all__ = ["write_tick", "write_event", "JOINT_NAMES", "joint_states", "CALIBRATION_PERIOD_S"]

JOINT_NAMES = tuple(f"{b}/joint{i}" for b in ("r1", "r2") for i in range(1, 9))
CALIBRATION_PERIOD_S = 1.0  # the camera model is re-sent once a second (late joiners, seeking)


def _json(x):
    """A JSON-ready value: finite float, int, bool, str, None (for a non-finite number) or a dict of them."""
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, dict):
        return {str(k): _json(v) for k, v in x.items()}
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    x = float(x)
    return x if math.isfinite(x) else None


def _row(t: float, values: dict, names: tuple[str, ...], channel: str) -> dict:
    unknown = values.keys() - set(names)
    if unknown:
        raise KeyError(f"{channel}: unknown fields {sorted(unknown)}; known: {names}")
    row = {k: _json(values.get(k)) for k in names}
    row["t"] = t
    return row


def _list(x) -> list[float]:
    return x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]


def _finite(x) -> np.ndarray | None:
    if x is None:
        return None
    x = np.array(x, float)
    return x if np.isfinite(x).all() else None


def joint_states(t: float, q, q_dot):
    """``foxglove.JointStates`` of ``q`` [rad | m] and ``q_dot`` [rad/s | m/s] (16,), :data:`JOINT_NAMES`."""
    from foxglove.messages import JointState, JointStates

    from controller.foxglove.convert import timestamp

    return JointStates(timestamp=timestamp(t), joints=[JointState(name=n, position=float(p), velocity=float(v))
                                                       for n, p, v in zip(JOINT_NAMES, q, q_dot, strict=True)])


def _pose(t: float, x):
    from foxglove.messages import PoseInFrame

    from controller.foxglove.convert import pose, timestamp

    return PoseInFrame(timestamp=timestamp(t), frame_id="world", pose=pose(x))


def _write_view(rec, t: float, frames_est, frames_true) -> None:
    """Transform tree, scene and (once a second) the camera model."""
    from controller.foxglove.camera import camera_calibration
    from controller.foxglove.frames import frame_transforms, optical_frame
    from controller.foxglove.scene import scene_update

    fe, ft, path = _finite(frames_est), _finite(frames_true), np.array(rec.tip_path)
    if fe is None:
        return
    rec.write("/tf", t, lambda: frame_transforms(t, fe, ft))
    rec.write("/scene", t, lambda: scene_update(t, fe, ft, path))
    if t >= rec.next_calibration_t:
        rec.next_calibration_t = t + CALIBRATION_PERIOD_S
        size = rec.image_size or (None, None)
        rec.write("/camera/calibration", t, lambda: camera_calibration(t, optical_frame(), width=size[0],
                                                                      height=size[1]))


def _write_tracker(rec, t: float, tip, frame_t, predicted) -> None:
    from controller.foxglove.camera import image_annotations

    rec.write("/tracker", t, _row(t, {"u": tip.u, "v": tip.v, "confidence": float(np.clip(tip.confidence, 0, 1)),
                                      "visible": bool(tip.visible), "frame_t": frame_t}, TIP_FIELDS, "/tracker"))
    tracked = (tip.u, tip.v) if tip.visible and tip.u is not None and tip.v is not None else None
    if tracked is not None:
        rec.pixel_path.append(tracked)
    path, size = list(rec.pixel_path), rec.image_size or (None, None)
    predicted = None if predicted is None else tuple(float(x) for x in predicted)
    rec.write("/camera/annotations", t, lambda: image_annotations(t, tracked, predicted, path, width=size[0],
                                                                  height=size[1]))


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
    rec.write("/fov_metrics", t, _row(t, fov, FOV_FIELDS, "/fov_metrics"))
    if k % POSE_EVERY == 0:
        for topic, x in (("/tip/pose_est", tip_pose_est), ("/tip/pose_true", tip_pose_true),
                         ("/camera/pose", camera_pose)):
            x = _finite(x)
            if x is not None:
                rec.write(topic, t, lambda x=x: _pose(t, x))
        tip_x = _finite(tip_pose_true if tip_pose_true is not None else tip_pose_est)
        if tip_x is not None:
            from controller.kinematics import dq

            rec.tip_path.append(dq.vec3(dq.translation(tip_x)))
    if frames_est is not None:
        _write_view(rec, t, frames_est, frames_true)
    if tip is not None:
        _write_tracker(rec, t, tip, frame_t, tip_pixel_est)
    if a_hat is not None:
        row = _row(t, {"error": error}, PARAMS_FIELDS, "/params")
        row["a_hat"] = _list(a_hat)
        rec.write("/params", t, row)
    if loop is not None:
        rec.write("/loop", t, _row(t, loop, LOOP_FIELDS, "/loop"))


_LOG_LEVELS = {"debug": "Debug", "info": "Info", "warning": "Warning", "error": "Error", "fault": "Fatal"}


def write_event(rec, event: dict) -> None:
    """An :class:`~controller.bus.messages.Event` (as a dict) as a ``foxglove.Event`` on ``/events``
    (its fields as metadata, for replay) and as a ``foxglove.Log`` on ``/log`` (name = kind)."""
    from foxglove.messages import Event, KeyValuePair, Log, LogLevel

    from controller.foxglove.convert import timestamp

    t = float(event["t"])
    fields = {k: str(event.get(k, "")) for k in ("seq", "level", "kind", "message")}
    level = getattr(LogLevel, _LOG_LEVELS.get(fields["level"], "Unknown"))
    rec.write("/events", t, lambda: Event(start_time=timestamp(t), end_time=timestamp(t),
                                          metadata=[KeyValuePair(key=k, value=v) for k, v in fields.items()]))
    rec.write("/log", t, lambda: Log(timestamp=timestamp(t), level=level, name=fields["kind"],
                                     message=fields["message"]))
