"""Writing a run's Foxglove view to any sink with ``write(topic, t, msg)`` and a :class:`RunView`
(``sink.view``): the MCAP :class:`~controller.runtime.recording.Recorder` and the live bridge's
:class:`~controller.foxglove.bridge.LiveSink`. Messages are handed over as callables (built where
the sink logs them: the recorder's thread, not the control tick) with copies of their inputs."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from controller.kinematics.camera import DEFAULT_INTRINSICS, DEFAULT_VIEW, Intrinsics, ViewLimits

__all__ = ["RunView", "row", "finite", "joint_states", "pose_in_frame", "image", "write_view", "write_tracker",
           "write_event", "JOINT_NAMES", "CALIBRATION_PERIOD_S", "PATH_LEN"]

JOINT_NAMES = tuple(f"{b}/joint{i}" for b in ("r1", "r2") for i in range(1, 9))
CALIBRATION_PERIOD_S = 1.0  # the camera model is re-sent once a second (late joiners, seeking)
VIEW_EVERY = 3  # transform tree and scene on every 3rd frame refresh (30 Hz -> 10 Hz): building them is the
# recorder's main cost, and the recorder shares the control loop's GIL (at 30 Hz: ~120 overruns in 30 s)
PATH_LEN = 60  # recent tip positions (50 Hz) / tracked pixels (≈ 32 Hz) drawn as the path: ≈ 1-2 s
_LOG_LEVELS = {"debug": "Debug", "info": "Info", "warning": "Warning", "error": "Error", "fault": "Fatal"}


@dataclass
class RunView:
    """What the view carries from one message to the next: the drill tip's recent positions [m]
    and tracked pixels (u, v) [px], the camera image's size (w, h) [px] once known, and when the
    camera model is due again [s]; and the rig it draws: the camera's intrinsics ``K`` (full resolution)
    and ``limits`` (FoV cone, focus band), the ``stage`` (radius, top z) [m]. Defaults: the paper's
    (``stage`` None: :func:`~controller.foxglove.scene.scene_update`'s)."""

    K: Intrinsics = DEFAULT_INTRINSICS
    limits: ViewLimits = DEFAULT_VIEW
    stage: tuple[float, float] | None = None
    tip_path: deque = field(default_factory=lambda: deque(maxlen=PATH_LEN))
    pixel_path: deque = field(default_factory=lambda: deque(maxlen=PATH_LEN))
    image_size: tuple[int, int] | None = None
    next_calibration_t: float = -math.inf
    refreshes: int = 0  # frame refreshes seen (the view is written on every VIEW_EVERY-th)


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


def row(t: float, values: dict, names: tuple[str, ...], channel: str) -> dict:
    """A ``fovcam.*`` row: every field of ``names`` (null where unknown), ``t`` [s]; refuses other fields."""
    unknown = values.keys() - set(names)
    if unknown:
        raise KeyError(f"{channel}: unknown fields {sorted(unknown)}; known: {names}")
    out = {k: _json(values.get(k)) for k in names}
    out["t"] = t
    return out


def finite(x) -> np.ndarray | None:
    """A float copy of ``x``, or None if it is None or not all finite."""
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


def pose_in_frame(t: float, x):
    """``foxglove.PoseInFrame`` (world) of a unit dual quaternion ``x`` (8,)."""
    from foxglove.messages import PoseInFrame

    from controller.foxglove.convert import pose, timestamp

    return PoseInFrame(timestamp=timestamp(t), frame_id="world", pose=pose(x))


def image(sink, t: float, jpeg: bytes, width: int | None = None, height: int | None = None) -> None:
    """A camera frame (JPEG) at ``t`` [s], ``width`` × ``height`` [px] when known, in the optical frame."""
    from foxglove.messages import CompressedImage

    from controller.foxglove.convert import timestamp
    from controller.foxglove.frames import optical_frame

    if width and height:
        sink.view.image_size = (int(width), int(height))
    sink.write("/camera/compressed", t, lambda: CompressedImage(timestamp=timestamp(t), frame_id=optical_frame(),
                                                                data=jpeg, format="jpeg"))


def write_view(sink, t: float, frames_est, frames_true=None) -> None:
    """Transform tree and scene from the frame poses (20, 8), on every ``VIEW_EVERY``-th refresh, and, once a
    second, the camera model."""
    from controller.foxglove.camera import camera_calibration
    from controller.foxglove.frames import frame_transforms, optical_frame
    from controller.foxglove.scene import scene_update

    v = sink.view
    v.refreshes += 1
    if (v.refreshes - 1) % VIEW_EVERY:
        return
    fe, ft, path = finite(frames_est), finite(frames_true), np.array(v.tip_path)
    if fe is None or fe.shape != (20, 8):
        return
    if ft is not None and ft.shape != (20, 8):
        ft = None
    sink.write("/tf", t, lambda: frame_transforms(t, fe, ft))
    sink.write("/scene", t, lambda: scene_update(t, fe, ft, path, *(v.stage or ()), view=v.limits))
    if t >= v.next_calibration_t:
        v.next_calibration_t = t + CALIBRATION_PERIOD_S
        w, h = v.image_size or (None, None)
        sink.write("/camera/calibration", t, lambda: camera_calibration(t, optical_frame(), v.K, width=w, height=h))


def write_tracker(sink, t: float, u, v, confidence: float, visible: bool, frame_t, predicted=None) -> None:
    """A tracker result on ``/tracker`` and the image overlays: tracked (u, v) [px], the estimated
    model's ``predicted`` (u, v) [px] or None, and the recent tracked path."""
    from controller.foxglove.camera import image_annotations
    from controller.foxglove.channels import TIP_FIELDS

    sink.write("/tracker", t, row(t, {"u": u, "v": v, "confidence": float(np.clip(confidence, 0, 1)),
                                      "visible": bool(visible), "frame_t": frame_t}, TIP_FIELDS, "/tracker"))
    view = sink.view
    tracked = (float(u), float(v)) if visible and u is not None and v is not None else None
    if tracked is not None:
        view.pixel_path.append(tracked)
    path, (w, h) = list(view.pixel_path), view.image_size or (None, None)
    predicted = None if predicted is None else tuple(float(x) for x in predicted)
    sink.write("/camera/annotations", t, lambda: image_annotations(t, tracked, predicted, path, view.K, w, h,
                                                                   view.limits.theta_safe))


def write_event(sink, event: dict) -> None:
    """An :class:`~controller.bus.messages.Event` (as a dict) as a ``foxglove.Event`` on ``/events``
    (its fields as metadata, for replay) and as a ``foxglove.Log`` on ``/log`` (name = kind)."""
    from foxglove.messages import Event, KeyValuePair, Log, LogLevel

    from controller.foxglove.convert import timestamp

    t = float(event["t"])
    fields = {k: str(event.get(k, "")) for k in ("seq", "level", "kind", "message")}
    level = getattr(LogLevel, _LOG_LEVELS.get(fields["level"], "Unknown"))
    sink.write("/events", t, lambda: Event(start_time=timestamp(t), end_time=timestamp(t),
                                           metadata=[KeyValuePair(key=k, value=v) for k, v in fields.items()]))
    sink.write("/log", t, lambda: Log(timestamp=timestamp(t), level=level, name=fields["kind"],
                                      message=fields["message"]))
