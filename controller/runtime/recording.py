"""MCAP recording of runs: one file per run under ``$FOVCAM_RUNS_DIR`` (default ``./runs``).

Written with the ``foxglove-sdk`` (its MCAP sink, one ``foxglove.Context`` per run) on the
channels of :mod:`controller.foxglove.channels`: Foxglove's well-known protobuf schemas where one
exists (transforms, scene, joint states, poses, camera image, calibration and overlays, events,
log), JSON rows with ``fovcam.*`` JSON Schemas for the run metrics, tracker output, parameter
estimate and loop timing. A recording opens in Foxglove as is (docs/foxglove.md).

The per-tick channels have one writer, :func:`controller.runtime.run_writer.write_tick`, used by
the live loop and by ``fovcam experiment``: a run from either path has the same channels and payloads.

Metadata ``run`` (written first) and ``metrics`` (written by :meth:`Recorder.finish`). Messages are
built and written on a background thread that hands the GIL back after every message (the control
loop's tick must never wait for a batch), in uncompressed chunks (the JPEG frames, most of a run,
do not compress, and zstd on a chunk held the GIL for milliseconds); chunks are flushed to the OS every ``flush_interval_s``,
so a SIGKILL loses at most that much: :func:`read_run` reads such a file leniently up to its last
complete chunk and decodes every message with its schema (protobuf or JSON).
"""

from __future__ import annotations

import json
import logging
import os
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from controller.control.fov_metrics import RowMetrics
from controller.foxglove.channels import FOV_FIELDS, LOOP_FIELDS, PARAMS_FIELDS, SCHEMAS, TIP_FIELDS, TOPICS

log = logging.getLogger(__name__)

__all__ = ["RUNS_ENV", "POSE_EVERY", "TOPICS", "SCHEMAS", "FOV_FIELDS", "TIP_FIELDS", "PARAMS_FIELDS",
           "LOOP_FIELDS", "Recorder", "RunFile", "read_run", "runs_dir", "new_run_id"]

RUNS_ENV = "FOVCAM_RUNS_DIR"
POSE_EVERY = 5  # ticks per pose message (50 Hz at 250 Hz)


def runs_dir() -> Path:
    return Path(os.environ.get(RUNS_ENV) or "runs")


def new_run_id(prefix: str = "run") -> str:
    return time.strftime(f"{prefix}-%Y%m%d-%H%M%S-") + f"{time.time_ns() % 1_000_000:06d}"


class Recorder:
    """Write one run to ``<directory>/<run_id>.mcap`` from any thread (non-blocking ``write``).

    ``view`` (:class:`~controller.foxglove.view.RunView`) carries the Foxglove view's recent tip path
    and image size from one message to the next, and the rig it draws (``run_view``: the camera's
    intrinsics and view limits, the stage; default the paper's). The view limits are also written to the
    run's metadata (``view``), so that metrics recomputed from its rows use the rig's θ_safe.
    """

    def __init__(self, directory: str | Path | None = None, run_id: str | None = None, metadata: dict | None = None,
                 flush_interval_s: float = 0.5, chunk_size: int = 512 * 1024, max_queue: int = 100_000,
                 run_view=None):
        import foxglove
        from foxglove.mcap import MCAPWriteOptions

        from controller.foxglove.channels import RunChannels
        from controller.foxglove.view import RunView

        self.run_id = run_id or new_run_id()
        self.directory = Path(directory) if directory is not None else runs_dir()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / f"{self.run_id}.mcap"
        ctx = foxglove.Context()
        self._writer = foxglove.open_mcap(self.path, allow_overwrite=True, context=ctx,
                                          writer_options=MCAPWriteOptions(chunk_size=chunk_size, profile="",
                                                                          compression=None, compression_threads=0))
        self._channels = RunChannels(ctx)
        self.view = run_view or RunView()
        lim = self.view.limits
        meta = {"run_id": self.run_id, "started_wall": f"{time.time():.3f}",
                "view": json.dumps({"theta_safe_deg": lim.theta_safe_deg,
                                    "focus_distance_m": lim.focus_distance, "focus_band_m": lim.focus_band})}
        meta.update({k: v if isinstance(v, str) else json.dumps(v) for k, v in (metadata or {}).items()})
        self._writer.write_metadata("run", meta)
        self._writer.flush()
        self.flush_interval_s, self.max_queue = flush_interval_s, max_queue
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self.counts: dict[str, int] = {t: 0 for t in TOPICS}
        self.dropped = 0
        self.metrics = RowMetrics(lim.theta_safe_deg)
        self._closed = False
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"recorder-{self.run_id}", daemon=True)
        self._thread.start()

    def write(self, topic: str, t: float, msg) -> None:
        """Queue ``msg`` on ``topic`` at log time ``t`` [s]; never blocks (drops and counts when full).

        ``msg``: a dict (``fovcam.*`` channels), a ``foxglove.messages`` object, or a callable
        without arguments that builds one on the writer thread (keeps the tick short)."""
        if self._closed:
            return
        if topic not in TOPICS:
            raise KeyError(f"unknown recording topic {topic!r}; known: {sorted(TOPICS)}")
        rows = TOPICS[topic].startswith("fovcam.")
        if isinstance(msg, dict) != rows:
            want = "a dict" if rows else "a foxglove message or a callable building one"
            raise TypeError(f"{topic} ({TOPICS[topic]}) takes {want}, got {type(msg).__name__}")
        if self._q.qsize() > self.max_queue:
            self.dropped += 1
            return
        if topic == "/fov_metrics":
            self.metrics.update(msg)
        self.counts[topic] += 1
        self._q.put((topic, t, msg))

    def image(self, t: float, jpeg: bytes, width: int | None = None, height: int | None = None) -> None:
        """A camera frame (JPEG) at ``t`` [s], ``width`` × ``height`` [px] when known."""
        from controller.foxglove.view import image

        image(self, t, jpeg, width, height)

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
                time.sleep(0)  # hand the GIL over between messages: a waiting loop tick takes it at once
            if done or time.monotonic() - last_flush >= self.flush_interval_s:
                self._writer.flush()  # finishes the chunk and hands it to the OS
                last_flush = time.monotonic()

    def _write_one(self, topic: str, t: float, msg) -> None:
        try:
            self._channels.log(topic, t, msg() if callable(msg) else msg)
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
        self._writer.write_metadata("metrics", {k: json.dumps(v, default=_json_default) for k, v in final.items()})
        self._channels.close()
        self._writer.close()
        return final


def _json_default(x):
    import numpy as np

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
        view = self.metadata.get("run", {}).get("view")
        m = RowMetrics() if view is None else RowMetrics(float(json.loads(view)["theta_safe_deg"]))
        for topic, _, msg in self.messages:
            if topic == "/fov_metrics":
                m.update(msg)
        out = m.result()
        out["recomputed"] = True
        return out


def _decoder(channel, schema):
    """bytes -> dict for one channel: JSON as is, protobuf through the schema's descriptors."""
    if channel.message_encoding == "json":
        return json.loads
    from mcap_protobuf.decoder import DecoderFactory

    from controller.foxglove.convert import to_dict

    decode = DecoderFactory().decoder_for(channel.message_encoding, schema)
    if decode is None:
        raise ValueError(f"{channel.topic}: no decoder for {channel.message_encoding!r}")
    return lambda data: to_dict(decode(data))


def read_run(path: str | Path, topics: set[str] | None = None, keep: bool = True) -> RunFile:
    """Read an MCAP run leniently: every complete record up to the end or the first damaged one.

    ``topics`` restricts which decoded messages are kept (counts cover all; ``/fov_metrics`` is
    always kept, for the metrics); ``keep=False`` keeps none.
    """
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    run = RunFile(Path(path))
    channels: dict[int, tuple[str, Channel, Schema | None]] = {}
    schemas: dict[int, Schema] = {}
    decoders: dict[int, object] = {}  # channel id -> bytes -> dict, made on its first kept message
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    s = schemas.get(rec.schema_id)
                    channels[rec.id] = (rec.topic, rec, s)
                    run.channels[rec.topic] = {"message_encoding": rec.message_encoding,
                                               "schema": None if s is None else s.name,
                                               "schema_encoding": None if s is None else s.encoding}
                elif isinstance(rec, Message):
                    topic, ch, s = channels.get(rec.channel_id, (f"#{rec.channel_id}", None, None))
                    run.counts[topic] = run.counts.get(topic, 0) + 1
                    if keep and (topics is None or topic in topics or topic == "/fov_metrics"):
                        if rec.channel_id not in decoders:
                            decoders[rec.channel_id] = _decoder(ch, s)
                        run.messages.append((topic, rec.log_time, decoders[rec.channel_id](rec.data)))
                elif isinstance(rec, Metadata):
                    run.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    run.complete = True
        except Exception as e:  # noqa: BLE001 - truncated file: keep what was read
            run.error = f"{type(e).__name__}: {e}"
    return run
