"""Recorded runs (MCAP files of the controller): list, metrics, download (regular files inside the
runs folder only, see :mod:`server.runs`; anything else is 404)."""

from __future__ import annotations

import os
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import Response, StreamingResponse
from pydantic import BaseModel

from server import runs as runs_mod
from server.auth import Viewer
from server.schemas import RunDetail, RunSummary, body_200, errors

router = APIRouter(tags=["runs"])


class RunTimeline(BaseModel):
    """A run's time line for the console's player: first and last log time and the camera frames' [s]."""

    t0: float
    t1: float
    frames: list[float]


@router.get(
    "/runs",
    response_model=list[RunSummary],
    responses=errors(401),
    summary="Recorded runs, newest first (id, size [bytes], modified [Unix s])",
)
def list_runs(request: Request, _: Viewer) -> list[dict]:
    return runs_mod.list_runs(request.app.state.settings.runs_dir)


def _open(request: Request, run_id: str):
    f = runs_mod.open_run(request.app.state.settings.runs_dir, run_id)
    if f is None:
        raise HTTPException(404, f"run {run_id[:128]!r} not found")
    return f


def _chunks(f, total: int, size: int = 1 << 16):
    """``total`` bytes of ``f`` (its size when opened: a run still being written grows) in chunks."""
    with f:
        while total > 0 and (chunk := f.read(min(size, total))):
            total -= len(chunk)
            yield chunk


@router.get(
    "/runs/{run_id}",
    response_model=RunDetail,
    responses=errors(401, 404),
    summary="A run's metadata and metrics (duration ratio, max deviation [deg], ...)",
)
def get_run(run_id: str, request: Request, _: Viewer) -> dict:
    with _open(request, run_id) as f:
        return {"id": run_id, "size_bytes": os.fstat(f.fileno()).st_size, **runs_mod.read_metadata(f)}


@router.get(
    "/runs/{run_id}/mcap",
    summary="Download the run's MCAP file",
    response_class=StreamingResponse,
    responses={**body_200("application/octet-stream"), **errors(401, 404)},
)
def download_run(run_id: str, request: Request, _: Viewer) -> StreamingResponse:
    f = _open(request, run_id)  # the file opened now is the one sent (no re-open by path)
    size = os.fstat(f.fileno()).st_size
    headers = {"Content-Length": str(size), "Content-Disposition": f'attachment; filename="{run_id}.mcap"'}
    return StreamingResponse(_chunks(f, size), media_type="application/octet-stream", headers=headers)


@router.get(
    "/runs/{run_id}/timeline",
    response_model=RunTimeline,
    responses=errors(401, 404),
    summary="A run's first and last log time and its camera frames' log times [s] (the console's player)",
)
def run_timeline(run_id: str, request: Request, _: Viewer) -> dict:
    with _open(request, run_id) as f:
        return runs_mod.camera_timeline(f)


@router.get(
    "/runs/{run_id}/camera.jpg",
    summary="The run's camera frame at log time t [s] (the last one at or before t)",
    response_class=Response,
    responses={**body_200("image/jpeg"), **errors(401, 404)},
)
def run_camera(run_id: str, request: Request, _: Viewer,
               t: Annotated[float, Query(ge=0.0, le=1e6, description="log time [s]")] = 0.0) -> Response:
    with _open(request, run_id) as f:
        jpeg = runs_mod.camera_frame(f, t)
    if jpeg is None:
        raise HTTPException(404, f"run {run_id[:128]!r} has no camera frame (or no index yet)")
    return Response(jpeg, media_type="image/jpeg", headers={"Cache-Control": "private, max-age=3600"})
