"""Recorded runs (MCAP files of the controller): list, metrics, download."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.responses import FileResponse

from server import runs as runs_mod
from server.auth import Principal, principal
from server.schemas import RunDetail, RunSummary, body_200, errors

router = APIRouter(tags=["runs"])
Viewer = Annotated[Principal, Depends(principal)]


@router.get(
    "/runs",
    response_model=list[RunSummary],
    responses=errors(401),
    summary="Recorded runs, newest first (id, size [bytes], modified [Unix s])",
)
def list_runs(request: Request, _: Viewer) -> list[dict]:
    return runs_mod.list_runs(request.app.state.settings.runs_dir)


def _path(request: Request, run_id: str):
    p = runs_mod.run_path(request.app.state.settings.runs_dir, run_id)
    if p is None:
        raise HTTPException(404, f"run {run_id!r} not found")
    return p


@router.get(
    "/runs/{run_id}",
    response_model=RunDetail,
    responses=errors(401, 404),
    summary="A run's metadata and metrics (duration ratio, max deviation [deg], ...)",
)
def get_run(run_id: str, request: Request, _: Viewer) -> dict:
    p = _path(request, run_id)
    return {"id": run_id, "size_bytes": p.stat().st_size, **runs_mod.read_metadata(p)}


@router.get(
    "/runs/{run_id}/mcap",
    summary="Download the run's MCAP file",
    response_class=FileResponse,
    responses={**body_200("application/octet-stream"), **errors(401, 404)},
)
def download_run(run_id: str, request: Request, _: Viewer) -> FileResponse:
    return FileResponse(
        _path(request, run_id), media_type="application/octet-stream", filename=f"{run_id}.mcap"
    )
