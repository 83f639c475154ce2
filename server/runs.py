"""Recorded runs (MCAP files the controller writes into ``$FOVCAM_RUNS_DIR``): list, metadata and
metrics. Reads the file format directly with ``mcap`` (no import of controller.runtime.recording)."""

from __future__ import annotations

import json
import re
from pathlib import Path

RUN_ID = re.compile(r"^[A-Za-z0-9_.\-]{1,128}$")


def run_path(runs_dir: Path, run_id: str) -> Path | None:
    """The file of ``run_id`` or None (ids are plain names: no path separators)."""
    if not RUN_ID.match(run_id) or run_id.startswith("."):
        return None
    p = Path(runs_dir) / f"{run_id}.mcap"
    return p if p.is_file() else None


def read_metadata(path: Path) -> dict:
    """``{"run": {...}, "metrics": {...}, "complete": bool}`` from an MCAP file, read leniently."""
    from mcap.records import Footer, Metadata
    from mcap.stream_reader import StreamReader

    meta, complete, error = {}, False, None
    with open(path, "rb") as f:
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
    d = Path(runs_dir)
    if not d.is_dir():
        return []
    out = []
    for p in sorted(d.glob("*.mcap"), key=lambda p: p.stat().st_mtime, reverse=True):
        st = p.stat()
        out.append({"id": p.stem, "size_bytes": st.st_size, "modified_unix_s": st.st_mtime})
    return out
