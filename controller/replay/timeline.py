"""A recorded run (:func:`~controller.runtime.recording.read_run`) as the bus samples its controller
published, in time order: ``state`` each tick, ``frames``, ``camera/jpeg``, ``tip``, ``params``,
``events`` when they were recorded. Pure: no bus, no clock.

``state`` is rebuilt from the tick's ``/fov_metrics`` row and ``/joint_states`` with the latest
recorded poses (50 Hz); ``frames`` from the transform tree (``/tf``) composed back to world poses.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from controller.bus.messages import MODES, Event, Frames, Params, State, Tip, camera_attachment
from controller.foxglove.frames import MODELS, WORLD, frame_names
from controller.kinematics import dq
from controller.kinematics.camera import DEFAULT_INTRINSICS

__all__ = ["Sample", "Timeline", "build_timeline", "frames_from_tf"]

TOPICS = {"/fov_metrics", "/joint_states", "/tip/pose_est", "/tip/pose_true", "/camera/pose", "/tf",
          "/camera/compressed", "/camera/calibration", "/tracker", "/params", "/events"}


@dataclass(frozen=True)
class Sample:
    """One bus sample: run time ``t`` [s], the publisher's name (``state``, ``frames``, ``camera``,
    ``tip``, ``params``, ``events``), the message (or JPEG bytes) and its attachment (camera)."""

    t: float
    key: str
    msg: object
    attachment: bytes | None = None


@dataclass(frozen=True)
class Timeline:
    samples: list[Sample]
    t0: float  # first sample [s]
    t1: float  # last sample [s]
    rate_hz: float
    mode: str
    setup: dict | None

    def start_index(self, t_from: float) -> int:
        """Index of the first sample at or after ``t0 + t_from`` [s]."""
        t = self.t0 + t_from
        return next((i for i, s in enumerate(self.samples) if s.t >= t), len(self.samples))


def _vec8(pose: dict) -> list[float]:
    p, o = pose["position"], pose["orientation"]
    return dq.from_rt([o["w"], o["x"], o["y"], o["z"]], [p["x"], p["y"], p["z"]]).tolist()


def _xyz(pose: dict) -> list[float]:
    p = pose["position"]
    return [p["x"], p["y"], p["z"]]


def frames_from_tf(msg: dict) -> tuple[list | None, list | None]:
    """The (20, 8) world poses (vec8) of the estimated and the true model from one ``/tf`` message."""
    edges = {tf["child_frame_id"]: tf for tf in msg["transforms"]}
    world: dict[str, np.ndarray] = {WORLD: np.array([1.0, 0, 0, 0, 0, 0, 0, 0])}

    def pose(frame: str) -> np.ndarray:
        if frame not in world:
            tf = edges[frame]
            r, p = tf["rotation"], tf["translation"]
            local = dq.from_rt([r["w"], r["x"], r["y"], r["z"]], [p["x"], p["y"], p["z"]])
            world[frame] = dq.mul(pose(tf["parent_frame_id"]), local)
        return world[frame]

    out = []
    for model in MODELS:
        names = frame_names(model)
        out.append([pose(n).tolist() for n in names] if names[0] in edges else None)
    return out[0], out[1]


def _stamp(t: dict) -> float:
    return t["sec"] + t["nsec"] * 1e-9


def build_timeline(run) -> Timeline:
    """The bus samples of ``run`` (a :class:`~controller.runtime.recording.RunFile` read with all
    of :data:`TOPICS`), sorted by time (stable: a tick's ``state`` before what it caused)."""
    meta = run.metadata.get("run", {})
    rate = float(json.loads(meta.get("rate_hz", "250")))
    mode = meta.get("mode") or meta.get("controller") or "kinematic"
    mode = mode if mode in MODES else "kinematic"
    setup = json.loads(meta["setup"]) if "setup" in meta else None
    msgs = sorted(((lt, i, topic, m) for i, (topic, lt, m) in enumerate(run.messages) if topic in TOPICS))
    samples: list[Sample] = []
    latest: dict[str, dict] = {}
    joints = None
    # the image size from the run's last camera model (the first ones may predate the first image)
    size = next(((m["width"], m["height"]) for topic, _, m in reversed(run.messages) if topic == "/camera/calibration"),
                (DEFAULT_INTRINSICS.width, DEFAULT_INTRINSICS.height))
    fov_in = fov_known = seq = 0
    tick = 0
    for _, _, topic, m in msgs:
        if topic in ("/tip/pose_est", "/tip/pose_true", "/camera/pose"):
            latest[topic] = m["pose"]
        elif topic == "/joint_states":
            joints = m["joints"]
        elif topic == "/fov_metrics":
            if joints is None:
                continue
            if m["in_fov"] is not None:
                fov_known += 1
                fov_in += bool(m["in_fov"])
            tip_est, tip_true, cam = (latest.get(k) for k in ("/tip/pose_est", "/tip/pose_true", "/camera/pose"))
            samples.append(Sample(m["t"], "state", State(
                t=m["t"], q=[j["position"] for j in joints], q_dot=[j["velocity"] for j in joints], mode=mode,
                motion=m["motion"] or "running", progress=min(1.0, max(0.0, m["progress"] or 0.0)),
                tip_position_est=None if tip_est is None else _xyz(tip_est),
                tip_position_true=None if tip_true is None else _xyz(tip_true),
                camera_pose=None if cam is None else _vec8(cam), angle_to_axis_deg=m["angle_to_axis_deg"],
                focus_distance_m=m["focus_distance_m"], in_fov=m["in_fov"],
                fov_ratio_so_far=fov_in / fov_known if fov_known else None, period_s=1.0 / rate,
                overruns=int(m["overruns"] or 0), qp_failures=int(m["qp_failures"] or 0), tick=tick,
                angle_to_axis_true_deg=m["angle_to_axis_true_deg"], measurement_error_deg=m["measurement_error_deg"])))
            tick += 1
        elif topic == "/tf":
            est, true = frames_from_tf(m)
            t = _stamp(m["transforms"][0]["timestamp"])
            samples.append(Sample(t, "frames", Frames(t, est, true)))
        elif topic == "/camera/compressed":
            t = _stamp(m["timestamp"])
            samples.append(Sample(t, "camera", m["data"], camera_attachment(seq, t, t, *size)))
            seq += 1
        elif topic == "/tracker":
            samples.append(Sample(m["t"], "tip", Tip(m["u"], m["v"], m["confidence"], m["visible"], m["frame_t"])))
        elif topic == "/params":
            samples.append(Sample(m["t"], "params", Params(m["t"], m["a_hat"], m["error"])))
        elif topic == "/events":
            f = {kv["key"]: kv["value"] for kv in m["metadata"]}
            t = _stamp(m["start_time"])
            samples.append(Sample(t, "events", Event(int(f["seq"]), t, f["level"], f["kind"], f["message"])))
    samples.sort(key=lambda s: s.t)
    t0, t1 = (samples[0].t, samples[-1].t) if samples else (0.0, 0.0)
    return Timeline(samples, t0, t1, rate, mode, setup)
