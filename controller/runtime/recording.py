"""MCAP recording of runs: one file per run under ``$FOVCAM_RUNS_DIR`` (default ``./runs``).

Channels (JSON message encoding, ``jsonschema`` schemas; Foxglove well-known names where they exist):

===================== ========================= ==========================================
topic                 schema                    rate
===================== ========================= ==========================================
/joint_states         fovcam.JointState         every tick (t [s], position, velocity)
/fov_metrics          fovcam.FovMetrics         every tick (:data:`FOV_FIELDS`; unknown: null)
/tip/pose_est         foxglove.PoseInFrame      every ``POSE_EVERY`` ticks (full pose)
/tip/pose_true        foxglove.PoseInFrame      every ``POSE_EVERY`` ticks (sim)
/camera/pose          foxglove.PoseInFrame      every ``POSE_EVERY`` ticks (estimated model)
/camera/compressed    foxglove.CompressedImage  each new frame (base64 JPEG; live, with a camera)
/tracker              fovcam.Tip                each new tracker result (:data:`TIP_FIELDS`)
/params               fovcam.Params             each change of a_hat (:data:`PARAMS_FIELDS`)
/loop                 fovcam.LoopStats          10 Hz (:data:`LOOP_FIELDS`; live only)
/events               fovcam.Event              on occurrence (live only)
===================== ========================= ==========================================

The per-tick channels have one writer, :func:`controller.runtime.run_writer.write_tick`, used by
the live loop and by ``fovcam experiment``: a run from either path has the same channels and payloads.

Metadata ``run`` (written first) and ``metrics`` (written by :meth:`Recorder.finish`). Messages are
serialised and written on a background thread; chunks are flushed to the OS every
``flush_interval_s``, so a SIGKILL loses at most that much: :func:`read_run` reads such a file
leniently up to its last complete chunk.
"""

from __future__ import annotations

import base64
import json
import logging
import os
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import orjson

from controller.control.fov_metrics import RowMetrics

log = logging.getLogger(__name__)

RUNS_ENV = "FOVCAM_RUNS_DIR"

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_V3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_Q = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_NUMS = {"type": "array", "items": {"type": "number"}}
POSE_EVERY = 5  # ticks per pose message (50 Hz at 250 Hz)
#: The fields of each per-tick payload, in order; every message carries all of them (null if unknown).
FOV_FIELDS = ("t", "angle_to_axis_deg", "angle_to_axis_true_deg", "in_fov", "focus_distance_m", "collision",
              "measurement_error_deg", "qp_failures", "overruns", "progress", "motion")
TIP_FIELDS = ("t", "u", "v", "confidence", "visible", "frame_t")
PARAMS_FIELDS = ("t", "a_hat", "error")
LOOP_FIELDS = ("t", "period_s", "lateness_p99_s", "overruns", "qp_failures", "adaptation_paused")


def _fields(names, **types) -> dict:
    return {"type": "object", "required": list(names),
            "properties": {k: types.get(k, {}) for k in names}}


SCHEMAS: dict[str, dict] = {
    "foxglove.PoseInFrame": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {"position": _V3, "orientation": _Q}}}},
    "foxglove.CompressedImage": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"}, "format": {"type": "string"}}},
    "fovcam.JointState": _fields(("t", "position", "velocity"), t={"type": "number"}, position=_NUMS,
                                 velocity=_NUMS),
    "fovcam.FovMetrics": _fields(FOV_FIELDS, t={"type": "number"}),
    "fovcam.Tip": _fields(TIP_FIELDS, t={"type": "number"}),
    "fovcam.Params": _fields(PARAMS_FIELDS, t={"type": "number"}, a_hat=_NUMS),
    "fovcam.LoopStats": _fields(LOOP_FIELDS, t={"type": "number"}),
    "fovcam.Event": {"type": "object"},
}
TOPICS: dict[str, str] = {
    "/joint_states": "fovcam.JointState", "/fov_metrics": "fovcam.FovMetrics",
    "/tip/pose_est": "foxglove.PoseInFrame", "/tip/pose_true": "foxglove.PoseInFrame",
    "/camera/pose": "foxglove.PoseInFrame", "/camera/compressed": "foxglove.CompressedImage",
    "/tracker": "fovcam.Tip", "/params": "fovcam.Params", "/loop": "fovcam.LoopStats", "/events": "fovcam.Event",
}


def runs_dir() -> Path:
    return Path(os.environ.get(RUNS_ENV) or "runs")


def new_run_id(prefix: str = "run") -> str:
    return time.strftime(f"{prefix}-%Y%m%d-%H%M%S-") + f"{time.time_ns() % 1_000_000:06d}"


def stamp(t: float) -> dict:
    sec = int(np.floor(t))
    return {"sec": sec, "nsec": int(round((t - sec) * 1e9)) % 1_000_000_000}


def pose_in_frame(t: float, x: np.ndarray, frame_id: str = "world") -> dict:
    """foxglove.PoseInFrame from a unit dual quaternion (8,), vec8 order."""
    from controller.kinematics import dq

    x = np.asarray(x, float)
    r, p = dq.rotation(x), dq.vec3(dq.translation(x))
    return {"timestamp": stamp(t), "frame_id": frame_id, "pose": {
        "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
        "orientation": {"x": float(r[1]), "y": float(r[2]), "z": float(r[3]), "w": float(r[0])}}}


class Recorder:
    """Write one run to ``<directory>/<run_id>.mcap`` from any thread (non-blocking ``write``)."""

    def __init__(self, directory: str | Path | None = None, run_id: str | None = None, metadata: dict | None = None,
                 flush_interval_s: float = 0.5, chunk_size: int = 512 * 1024, max_queue: int = 100_000):
        from mcap.writer import CompressionType, Writer

        self.run_id = run_id or new_run_id()
        self.directory = Path(directory) if directory is not None else runs_dir()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / f"{self.run_id}.mcap"
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="fovcam")
        schema_ids = {name: self._writer.register_schema(name, "jsonschema", json.dumps(s).encode())
                      for name, s in SCHEMAS.items()}
        self._channels = {topic: self._writer.register_channel(topic, "json", schema_ids[name])
                          for topic, name in TOPICS.items()}
        meta = {"run_id": self.run_id, "started_wall": f"{time.time():.3f}"}
        meta.update({k: v if isinstance(v, str) else json.dumps(v) for k, v in (metadata or {}).items()})
        self._writer.add_metadata("run", meta)
        self._writer.flush()
        self._file.flush()
        self.flush_interval_s, self.max_queue = flush_interval_s, max_queue
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self.counts: dict[str, int] = {t: 0 for t in TOPICS}
        self.dropped = 0
        self.metrics = RowMetrics()
        self._closed = False
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"recorder-{self.run_id}", daemon=True)
        self._thread.start()

    def write(self, topic: str, t: float, msg: dict) -> None:
        """Queue ``msg`` on ``topic`` at log time ``t`` [s]; never blocks (drops and counts when full)."""
        if self._closed:
            return
        if topic not in self._channels:
            raise KeyError(f"unknown recording topic {topic!r}; known: {sorted(self._channels)}")
        if self._q.qsize() > self.max_queue:
            self.dropped += 1
            return
        if topic == "/fov_metrics":
            self.metrics.update(msg)
        self.counts[topic] += 1
        self._q.put((topic, t, msg))

    def image(self, t: float, jpeg: bytes, frame_id: str = "camera") -> None:
        self.write("/camera/compressed", t, {"timestamp": stamp(t), "frame_id": frame_id, "format": "jpeg",
                                             "data": jpeg})

    def _run(self) -> None:
        # Wake every 50 ms and drain in a batch: one GIL hand-off per batch, not one per message,
        # so the control loop thread is not preempted at every write.
        try:  # below the control loop: recording may lag, never the loop (Linux: per-thread nice)
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 5)
        except (OSError, AttributeError):
            pass
        last_flush = time.monotonic()
        done = False
        while not done:
            self._wake.wait(0.05)
            while True:
                try:
                    topic, t, msg = self._q.get_nowait()
                except queue.Empty:
                    break
                if topic is None:  # sentinel from finish()
                    done = True
                    break
                self._write_one(topic, t, msg)
            if done or time.monotonic() - last_flush >= self.flush_interval_s:
                self._writer.flush()  # finishes the chunk and hands it to the OS
                last_flush = time.monotonic()

    def _write_one(self, topic: str, t: float, msg: dict) -> None:
        try:
            if topic == "/camera/compressed":
                msg = dict(msg, data=base64.b64encode(msg["data"]).decode())
            data = orjson.dumps(msg, default=_json_default, option=orjson.OPT_SERIALIZE_NUMPY)
            ns = max(0, int(t * 1e9))
            self._writer.add_message(self._channels[topic], ns, data, ns)
        except Exception:  # noqa: BLE001
            log.exception("recording %s failed", topic)

    def finish(self, metrics: dict | None = None) -> dict:
        """Drain the queue, write ``metrics`` metadata (default: the accumulated ones), close."""
        if self._closed:
            return {}
        self._closed = True
        self._q.put((None, 0.0, None))
        self._wake.set()
        self._thread.join()
        final = self.metrics.result()
        final.update(metrics or {})
        final["dropped_messages"] = self.dropped
        self._writer.add_metadata("metrics", {k: json.dumps(v, default=_json_default) for k, v in final.items()})
        self._writer.finish()
        self._file.close()
        return final


def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


@dataclass
class RunFile:
    """A run read back: ``metadata`` (name -> dict), ``channels`` registered, ``counts`` per topic,
    ``complete`` (has footer)."""

    path: Path
    metadata: dict[str, dict] = field(default_factory=dict)
    channels: dict[str, dict] = field(default_factory=dict)  # topic -> message_encoding, schema, schema_encoding
    counts: dict[str, int] = field(default_factory=dict)
    complete: bool = False
    error: str | None = None
    messages: list[tuple[str, int, dict]] = field(default_factory=list)

    @property
    def metrics(self) -> dict:
        """Stored metrics if the run finished, else recomputed from ``/fov_metrics``."""
        if "metrics" in self.metadata:
            return {k: json.loads(v) for k, v in self.metadata["metrics"].items()}
        m = RowMetrics()
        for topic, _, msg in self.messages:
            if topic == "/fov_metrics":
                m.update(msg)
        out = m.result()
        out["recomputed"] = True
        return out


def read_run(path: str | Path, topics: set[str] | None = None, keep: bool = True) -> RunFile:
    """Read an MCAP run leniently: every complete record up to the end or the first damaged one.

    ``topics`` restricts which decoded messages are kept (counts cover all); ``keep=False`` keeps none.
    """
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    run = RunFile(Path(path))
    channels: dict[int, str] = {}
    schemas: dict[int, Schema] = {}
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                    s = schemas.get(rec.schema_id)
                    run.channels[rec.topic] = {"message_encoding": rec.message_encoding,
                                               "schema": None if s is None else s.name,
                                               "schema_encoding": None if s is None else s.encoding}
                elif isinstance(rec, Message):
                    topic = channels.get(rec.channel_id, f"#{rec.channel_id}")
                    run.counts[topic] = run.counts.get(topic, 0) + 1
                    if keep and (topics is None or topic in topics or topic == "/fov_metrics"):
                        run.messages.append((topic, rec.log_time, json.loads(rec.data)))
                elif isinstance(rec, Metadata):
                    run.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    run.complete = True
        except Exception as e:  # noqa: BLE001 - truncated file: keep what was read
            run.error = f"{type(e).__name__}: {e}"
    return run
