"""Recorded runs (MCAP files the controller writes into ``$FOVCAM_RUNS_DIR``): list, metadata and
metrics. Reads the file format directly with ``mcap`` (no import of controller.runtime.recording).

Only regular files directly inside the runs folder are served: the id is a plain name (no path
separators, no leading dot), the file is opened with ``O_NOFOLLOW`` (a symlink, even one pointing
inside the folder, is refused by the kernel, so no check-then-open race) and ``O_NONBLOCK`` (a FIFO
cannot hang the open), and what was opened must be a regular file (``fstat``). Anything else is
"not found". Listing applies the same rule with ``lstat``.
"""

from __future__ import annotations

import json
import os
import re
import stat
from pathlib import Path
from typing import BinaryIO

RUN_ID = re.compile(r"^[A-Za-z0-9_.\-]{1,128}$")


def open_regular(path: Path) -> BinaryIO | None:
    """``path`` opened for reading (binary, caller closes) if it is a regular file and not a symlink
    (``O_NOFOLLOW``; ``O_NONBLOCK`` so that a FIFO cannot hang the open), else None."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        return None
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def open_run(runs_dir: Path, run_id: str) -> BinaryIO | None:
    """The open MCAP file of ``run_id`` (binary, caller closes) or None (see the module's rule)."""
    if not RUN_ID.match(run_id) or run_id.startswith("."):
        return None
    return open_regular(Path(runs_dir) / f"{run_id}.mcap")


def read_metadata(f: BinaryIO) -> dict:
    """``{"run": {...}, "metrics": {...}, "complete": bool}`` from an open MCAP file, read leniently."""
    from mcap.records import Footer, Metadata
    from mcap.stream_reader import StreamReader

    meta, complete, error = {}, False, None
    try:
        for rec in StreamReader(f, skip_magic=False).records:
            if isinstance(rec, Metadata):
                meta[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Footer):
                complete = True
    except Exception as e:  # noqa: BLE001 - truncated (still being written, or killed)
        error = f"{type(e).__name__}: {e}"
    metrics = {}
    for k, v in meta.get("metrics", {}).items():
        try:
            metrics[k] = json.loads(v)
        except ValueError:
            metrics[k] = v
    return {"run": meta.get("run", {}), "metrics": metrics, "complete": complete, "read_error": error}


def list_runs(runs_dir: Path) -> list[dict]:
    """Regular ``<id>.mcap`` files in the folder (no symlinks), newest first: id, size [bytes], mtime [s]."""
    d = Path(runs_dir)
    if not d.is_dir():
        return []
    out = []
    for p in d.glob("*.mcap"):
        st = p.lstat()
        if stat.S_ISREG(st.st_mode) and RUN_ID.match(p.stem) and not p.stem.startswith("."):
            out.append({"id": p.stem, "size_bytes": st.st_size, "modified_unix_s": st.st_mtime})
    return sorted(out, key=lambda r: r["modified_unix_s"], reverse=True)


CAMERA_TOPIC = "/camera/compressed"


def camera_timeline(f: BinaryIO) -> dict:
    """``{"t0", "t1", "frames"}`` of an open MCAP run: its first and last log time and the log times of
    its camera frames (``/camera/compressed``), all [s]; read leniently (a run still being written)."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    cams, frames, t0, t1 = set(), [], None, None
    try:
        for rec in StreamReader(f, skip_magic=False).records:
            if isinstance(rec, Channel) and rec.topic == CAMERA_TOPIC:
                cams.add(rec.id)
            elif isinstance(rec, Message):
                t = rec.log_time * 1e-9
                t0 = t if t0 is None else min(t0, t)
                t1 = t if t1 is None else max(t1, t)
                if rec.channel_id in cams:
                    frames.append(t)
    except Exception:  # noqa: BLE001 - truncated: what was read
        pass
    return {"t0": t0 or 0.0, "t1": t1 or 0.0, "frames": sorted(frames)}


def camera_frame(f: BinaryIO, t: float) -> bytes | None:
    """The JPEG of the last camera frame logged at or before ``t`` [s] (the first one before it
    starts), through the file's index; None without frames or index (a run still being written)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    try:
        ns = max(0, int(t * 1e9))
        for it in (reader.iter_decoded_messages(topics=[CAMERA_TOPIC], ending_at=ns, reverse=True),
                   reader.iter_decoded_messages(topics=[CAMERA_TOPIC])):
            for _schema, _channel, _message, image in it:
                return bytes(image.data)
    except (McapError, EOFError, ValueError):
        return None
    return None
