"""The channels of a run, one table for the MCAP recording and the live Foxglove bridge.

Foxglove well-known schemas (protobuf, from ``foxglove-sdk``) wherever one exists; the run's own
rows (JSON, ``jsonschema`` schemas named ``fovcam.*``) where none does:

====================== ========================== =============================================
topic                  schema                     content
====================== ========================== =============================================
/tf                    foxglove.FrameTransforms   world → stage → links → drill tip / camera
                                                  (est, and true in sim; :mod:`.frames`)
/scene                 foxglove.SceneUpdate       links, stage, FoV cone, focus band, ghost, path
/joint_states          foxglove.JointStates       q [rad | m], q̇ [rad/s | m/s], 16 joints
/tip/pose_est          foxglove.PoseInFrame       drill tip, estimated model (world)
/tip/pose_true         foxglove.PoseInFrame       drill tip, true model (sim)
/camera/pose           foxglove.PoseInFrame       camera frame, estimated model (world)
/camera/compressed     foxglove.CompressedImage   JPEG frames (live, with a camera)
/camera/calibration    foxglove.CameraCalibration pinhole model of the recorded image size
/camera/annotations    foxglove.ImageAnnotations  FoV rectangle, θ_safe circle, tips, path
/events                foxglove.Event             the bus's events (metadata: seq, level, kind,
                                                  message), for the timeline and for replay
/log                   foxglove.Log               the same events for the Log panel
/fov_metrics           fovcam.FovMetrics          per-tick run metrics (:data:`FOV_FIELDS`)
/tracker               fovcam.Tip                 tracker output with confidence
/params                fovcam.Params              parameter estimate a_hat (88,) and its error
/loop                  fovcam.LoopStats           loop timing (live)
====================== ========================== =============================================
"""

from __future__ import annotations

import json

import foxglove
import foxglove.channels as fc
import orjson

__all__ = ["TOPICS", "SCHEMAS", "FOV_FIELDS", "TIP_FIELDS", "PARAMS_FIELDS", "LOOP_FIELDS", "RunChannels"]

#: The fields of each row payload, in order; every message carries all of them (null if unknown).
FOV_FIELDS = ("t", "angle_to_axis_deg", "angle_to_axis_true_deg", "in_fov", "focus_distance_m", "collision",
              "measurement_error_deg", "qp_failures", "overruns", "progress", "motion")
TIP_FIELDS = ("t", "u", "v", "confidence", "visible", "frame_t")
PARAMS_FIELDS = ("t", "a_hat", "error")
LOOP_FIELDS = ("t", "period_s", "lateness_p99_s", "overruns", "qp_failures", "adaptation_paused")
_NUMS = {"type": "array", "items": {"type": "number"}}


def _fields(names, **types) -> dict:
    return {"type": "object", "required": list(names),
            "properties": {k: types.get(k, {}) for k in names}}


#: JSON Schemas of the run's own rows (no Foxglove schema exists for them).
SCHEMAS: dict[str, dict] = {
    "fovcam.FovMetrics": _fields(FOV_FIELDS, t={"type": "number"}),
    "fovcam.Tip": _fields(TIP_FIELDS, t={"type": "number"}),
    "fovcam.Params": _fields(PARAMS_FIELDS, t={"type": "number"}, a_hat=_NUMS),
    "fovcam.LoopStats": _fields(LOOP_FIELDS, t={"type": "number"}),
}
TOPICS: dict[str, str] = {
    "/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate", "/joint_states": "foxglove.JointStates",
    "/tip/pose_est": "foxglove.PoseInFrame", "/tip/pose_true": "foxglove.PoseInFrame",
    "/camera/pose": "foxglove.PoseInFrame", "/camera/compressed": "foxglove.CompressedImage",
    "/camera/calibration": "foxglove.CameraCalibration", "/camera/annotations": "foxglove.ImageAnnotations",
    "/log": "foxglove.Log", "/fov_metrics": "fovcam.FovMetrics", "/tracker": "fovcam.Tip",
    "/params": "fovcam.Params", "/loop": "fovcam.LoopStats", "/events": "foxglove.Event",
}


def _channel(topic: str, schema: str, context):
    if schema.startswith("foxglove."):
        return getattr(fc, schema.split(".", 1)[1] + "Channel")(topic, context=context)
    s = foxglove.Schema(name=schema, encoding="jsonschema", data=json.dumps(SCHEMAS[schema]).encode())
    return foxglove.Channel(topic, schema=s, message_encoding="json", context=context)


class RunChannels:
    """All run channels declared on one ``foxglove.Context`` (its sinks: an MCAP file, a WebSocket server)."""

    def __init__(self, context: foxglove.Context):
        self.context = context
        self._channels = {topic: _channel(topic, schema, context) for topic, schema in TOPICS.items()}

    def log(self, topic: str, t: float, msg) -> None:
        """Log ``msg`` (a ``foxglove.messages`` object, or a dict on a ``fovcam.*`` channel) at log time ``t`` [s]."""
        ch = self._channels[topic]
        if isinstance(msg, dict):
            msg = orjson.dumps(msg, default=_json_default, option=orjson.OPT_SERIALIZE_NUMPY)
        ch.log(msg, log_time=max(0, int(round(t * 1e9))))

    def close(self) -> None:
        for ch in self._channels.values():
            ch.close()


def _json_default(x):
    import numpy as np

    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
