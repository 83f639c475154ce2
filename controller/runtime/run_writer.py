"""One tick of a run to its MCAP channels: the one writer of the live loop and of ``fovcam experiment``.

Both paths hand :func:`write_tick` what they know of the tick; it writes the same channels with
the same payloads (the field lists and schemas of :mod:`controller.runtime.recording`), so runs
from the two paths can be compared. A field a path cannot know is null, never missing.
"""

from __future__ import annotations

import math

import numpy as np

from controller.runtime.recording import (
    FOV_FIELDS,
    LOOP_FIELDS,
    PARAMS_FIELDS,
    POSE_EVERY,
    TIP_FIELDS,
    pose_in_frame,
)

__all__ = ["write_tick"]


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


def write_tick(rec, k: int, t: float, q, q_dot, fov: dict, *, tip_pose_est=None, tip_pose_true=None,
               camera_pose=None, tip=None, frame_t: float | None = None, a_hat=None, error: dict | None = None,
               loop: dict | None = None) -> None:
    """Write tick ``k`` at time ``t`` [s] to ``rec`` (a :class:`~controller.runtime.recording.Recorder`).

    ``q``, ``q_dot`` (16,); ``fov`` the :data:`~controller.runtime.recording.FOV_FIELDS` this path
    knows (the rest are written as null); ``tip_pose_est``, ``tip_pose_true``, ``camera_pose`` unit
    dual quaternions (8,), written every ``POSE_EVERY`` ticks (a None or non-finite one is left out); ``tip`` a
    new tracker result (``u``, ``v``, ``confidence``, ``visible``) of frame time ``frame_t`` [s];
    ``a_hat`` (88,) only on the tick it changed, with its ``error`` per parameter kind (sim) or
    None; ``loop`` the loop's timing stats (:data:`~controller.runtime.recording.LOOP_FIELDS`) when
    due, or None.
    """
    rec.write("/joint_states", t, {"t": t, "position": _list(q), "velocity": _list(q_dot)})
    rec.write("/fov_metrics", t, _row(t, fov, FOV_FIELDS, "/fov_metrics"))
    if k % POSE_EVERY == 0:
        for topic, x in (("/tip/pose_est", tip_pose_est), ("/tip/pose_true", tip_pose_true),
                         ("/camera/pose", camera_pose)):
            if x is not None and np.isfinite(x).all():
                rec.write(topic, t, pose_in_frame(t, x))
    if tip is not None:
        rec.write("/tracker", t, _row(t, {"u": tip.u, "v": tip.v, "confidence": float(np.clip(tip.confidence, 0, 1)),
                                          "visible": bool(tip.visible), "frame_t": frame_t}, TIP_FIELDS, "/tracker"))
    if a_hat is not None:
        row = _row(t, {"error": error}, PARAMS_FIELDS, "/params")
        row["a_hat"] = _list(a_hat)
        rec.write("/params", t, row)
    if loop is not None:
        rec.write("/loop", t, _row(t, loop, LOOP_FIELDS, "/loop"))
