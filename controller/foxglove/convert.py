"""Small conversions between the controller's types and ``foxglove.messages``: time stamps,
poses (unit dual quaternions, vec8), and decoded protobuf messages to plain dicts."""

from __future__ import annotations

import math

import numpy as np
from foxglove.messages import Pose, Quaternion, Timestamp, Vector3

from controller.kinematics import dq

__all__ = ["timestamp", "pose", "rt", "relative", "to_dict"]


def timestamp(t: float) -> Timestamp:
    """``foxglove.Timestamp`` of ``t`` [s] (log time of the run: controller time)."""
    sec = math.floor(t)
    return Timestamp(sec=int(sec), nsec=min(999_999_999, int(round((t - sec) * 1e9))))


def rt(x) -> tuple[Vector3, Quaternion]:
    """Translation [m] and rotation of a unit dual quaternion ``x`` (8,) as Foxglove types."""
    x = np.asarray(x, float)
    r, p = dq.rotation(x), dq.vec3(dq.translation(x))
    return (Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            Quaternion(x=float(r[1]), y=float(r[2]), z=float(r[3]), w=float(r[0])))


def pose(x) -> Pose:
    """``foxglove.Pose`` of a unit dual quaternion ``x`` (8,)."""
    p, q = rt(x)
    return Pose(position=p, orientation=q)


def relative(parent, child) -> np.ndarray:
    """``child`` expressed in ``parent`` (both unit dual quaternions in one frame): parent* ⊗ child."""
    return dq.normalize(dq.mul(dq.conj(np.asarray(parent, float)), np.asarray(child, float)))


def to_dict(msg) -> dict:
    """A decoded protobuf message as a plain dict: field names as in the schema, repeated fields as
    lists, ``google.protobuf.Timestamp`` / ``Duration`` as ``{"sec", "nsec"}``, bytes kept as bytes."""
    name = msg.DESCRIPTOR.full_name
    if name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
        return {"sec": msg.seconds, "nsec": msg.nanos}
    out = {}
    for f in msg.DESCRIPTOR.fields:
        v = getattr(msg, f.name)
        if f.message_type is not None:
            if f.is_repeated:
                out[f.name] = [to_dict(m) for m in v]
            elif msg.HasField(f.name):
                out[f.name] = to_dict(v)
            else:
                out[f.name] = None
        elif f.enum_type is not None and not f.is_repeated:
            out[f.name] = f.enum_type.values_by_number[v].name if v in f.enum_type.values_by_number else v
        else:
            out[f.name] = list(v) if f.is_repeated else v
    return out
