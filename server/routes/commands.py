"""Mutating routes. Roles: ``POST /estop`` any operator (no lease needed); trajectory upload any
operator; everything that moves the robot or changes its mode needs the lease. Commands are Zenoh
queries to ``fovcam/<system>/cmd/<name>``: the controller's reply is returned (200 accepted,
409 rejected with its reason, 503 no reply). Bad input is 4xx with ``detail`` naming field + limit.
"""

from __future__ import annotations

import asyncio
import json
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Depends, HTTPException, Request

from controller.bus.fields import ValidationError
from controller.runtime.commands import in_world, payload
from server import trajectories as tj
from server.auth import Operator, Principal, Viewer, lease_holder
from server.schemas import (
    CommandResult,
    FieldErrorOut,
    LeaseInfo,
    ModeBody,
    TeleopBody,
    TrajectoryOut,
    errors,
)

router = APIRouter(tags=["commands"])
Holder = Annotated[Principal, Depends(lease_holder)]


async def send(request: Request, name: str, who: Principal | None = None, **fields) -> CommandResult:
    """Query the controller on behalf of ``who`` (the ``sender``, with this console's lease token);
    raise 409/503 on rejection / no reply."""
    sender = request.app.state.lease.sender(who) if hasattr(request.app.state.lease, "sender") else None
    reply = await asyncio.to_thread(request.app.state.bridge.command, name, payload(name, **fields), sender)
    outcome = command_outcome(reply)
    request.app.state.metrics.command(name, outcome)
    if outcome != "accepted":
        raise HTTPException(503 if outcome == "no_reply" else 409, f"{name}: {reply.reason}")
    return CommandResult(command=name, accepted=True, reason=reply.reason, data=reply.data)


def show_planned(app, position: np.ndarray) -> None:
    """The planned tip path (N, 3) [m, world]: drawn in the 3D view, and ≤ 200 points of it kept for
    the camera overlay (projected per telemetry message, :func:`server.telemetry.snapshot`)."""
    p = np.asarray(position, dtype=float).reshape(-1, 3)
    app.state.planned_path = p[tj.even_indices(len(p))]
    if app.state.scene is not None:
        app.state.scene.set_planned(p)


def command_outcome(reply) -> str:
    """``accepted``, ``rejected`` (the controller said no) or ``no_reply`` (offline, bus down)."""
    if reply.accepted:
        return "accepted"
    no_reply = reply.reason.startswith("no reply") or "no Zenoh session" in reply.reason
    return "no_reply" if no_reply else "rejected"


# what each kind of route can answer besides 200 (FastAPI adds 422 for routes with a typed body)
COMMAND_ERRORS = errors(401, 403, 409, 503)  # 409: lease, or the controller said no
BODY_COMMAND_ERRORS = errors(400, 401, 403, 409, 503)  # + 400: a body that is not JSON
LEASE_ERRORS = errors(401, 403, 409)


def _bad(e: ValidationError) -> HTTPException:
    return HTTPException(422, {"field": e.field, "reason": e.reason, "message": str(e)})


UPLOAD_DOC = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {
                "schema": {
                    "type": "object",
                    "required": ["t", "position"],
                    "properties": {
                        "t": {
                            "type": "array",
                            "items": {"type": "number"},
                            "description": "times [s], strictly increasing",
                        },
                        "position": {
                            "type": "array",
                            "items": {"type": "array", "items": {"type": "number"}},
                            "description": "tip positions [m], (N, 3)",
                        },
                        "orientation": {
                            "type": "array",
                            "description": "optional unit quaternions (qw, qx, qy, qz), (N, 4)",
                        },
                        "name": {"type": "string"},
                    },
                }
            },
            "text/csv": {
                "schema": {"type": "string", "description": "rows t,x,y,z[,qw,qx,qy,qz], optional header"}
            },
            "multipart/form-data": {
                "schema": {"type": "object", "properties": {"file": {"type": "string", "format": "binary"}}}
            },
        },
    }
}


@router.post(
    "/trajectories",
    response_model=TrajectoryOut,
    status_code=201,
    openapi_extra=UPLOAD_DOC,
    responses={
        **errors(400, 401, 403, 413, 415),
        422: {"model": FieldErrorOut, "description": "Invalid trajectory: the field and its limit"},
    },
    summary="Upload and validate a tip trajectory (JSON, CSV body or CSV file upload)",
)
async def upload_trajectory(request: Request, who: Operator, frame: str | None = None) -> TrajectoryOut:
    """``frame``: ``world`` (default) or ``tip`` (positions relative to the current tip; also as a JSON
    field ``frame`` or a CSV line ``# frame: tip``)."""
    limit = request.app.state.settings.max_body_bytes  # the whole body: server.guard.Guard
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    name = "upload"
    st = request.app.state.store.get("state")
    tip = None if st is None or st.tip_position_est is None else list(st.tip_position_est)
    ws = request.app.state.work_area.workspace  # the rig's: the controller checks against the same
    try:
        if ctype == "application/json":
            body = await request.body()
            try:
                d = json.loads(body)
            except ValueError as e:
                raise ValidationError("body", f"not valid JSON ({e})") from None
            except RecursionError:
                raise ValidationError("body", "JSON nested too deeply") from None
            name = str(d.get("name") or name) if isinstance(d, dict) else name
            up = await asyncio.to_thread(tj.from_json, d, frame, tip, ws)
        elif ctype in ("text/csv", "text/plain"):
            up = await asyncio.to_thread(tj.from_csv, (await request.body()).decode("utf-8", "replace"), frame, tip, ws)
        elif ctype == "multipart/form-data":
            form = await request.form(max_files=1, max_fields=4, max_part_size=limit)
            f = form.get("file")
            if f is None or isinstance(f, str):
                raise ValidationError("file", "multipart upload needs a 'file' part with the CSV")
            name = f.filename or name
            up = await asyncio.to_thread(tj.from_csv, (await f.read()).decode("utf-8", "replace"), frame, tip, ws)
        else:
            raise HTTPException(
                415,
                f"content-type: {ctype or 'missing'!r} not accepted; use application/json, "
                "text/csv or multipart/form-data (field 'file')",
            )
    except ValidationError as e:
        raise _bad(e) from None
    e = request.app.state.trajectories.add(up, name, who.name)
    show_planned(request.app, up.world.position)  # previewed in 3D and in the camera view before Start
    return TrajectoryOut(id=e["id"], name=e["name"], owner=e["owner"], preview=e["preview"])


@router.post(
    "/trajectories/paper-circle",
    response_model=TrajectoryOut,
    status_code=201,
    responses=errors(401, 403),
    summary="Upload the experiment's circle (the paper's: r 4 cm around the stage axis at z 0.12 m, 30 s; "
    "with a rig file, its [workspace] circle), world frame",
)
def upload_paper_circle(request: Request, who: Operator) -> TrajectoryOut:
    wa = request.app.state.work_area
    world = in_world(wa.circle, "world", None, wa.workspace)  # the controller's own circle, checked by its own rules
    up = tj.Upload(world, "world", world)
    e = request.app.state.trajectories.add(up, wa.circle_name, who.name)
    show_planned(request.app, up.world.position)
    return TrajectoryOut(id=e["id"], name=e["name"], owner=e["owner"], preview=e["preview"])


@router.get(
    "/trajectories/{tid}",
    response_model=TrajectoryOut,
    responses=errors(401, 404),
    summary="A validated trajectory's preview",
)
def get_trajectory(tid: str, request: Request, _: Viewer) -> TrajectoryOut:
    e = request.app.state.trajectories.get(tid)
    if e is None:
        raise HTTPException(404, f"trajectory {tid!r} not found")
    return TrajectoryOut(id=e["id"], name=e["name"], owner=e["owner"], preview=e["preview"])


@router.post(
    "/trajectories/{tid}/start",
    response_model=CommandResult,
    responses={**COMMAND_ERRORS, **errors(404)},
    summary="Load the trajectory into the controller and start it (needs the lease)",
)
async def start_trajectory(tid: str, request: Request, who: Holder) -> CommandResult:
    e = request.app.state.trajectories.get(tid)
    if e is None:
        raise HTTPException(404, f"trajectory {tid!r} not found")
    traj = e["trajectory"]
    load = traj.to_payload()
    load.pop("schema"), load.pop("version")
    load["frame"] = e["frame"]  # a tip-relative one is anchored by the controller at the tip it has now
    loaded = await send(request, "load_trajectory", who, **load)
    res = await send(request, "start", who)
    res.data = {**loaded.data, **res.data, "trajectory_id": tid}
    st = request.app.state.store.get("state")  # (send raised unless both were accepted)
    anchor = 0.0 if e["frame"] == "world" or st is None else np.asarray(st.tip_position_est, dtype=float)
    show_planned(request.app, traj.position + anchor)
    return res


@router.post(
    "/motion/pause",
    response_model=CommandResult,
    responses=COMMAND_ERRORS,
    summary="Pause the running trajectory",
)
async def pause(request: Request, who: Holder) -> CommandResult:
    return await send(request, "pause", who)


@router.post(
    "/motion/resume",
    response_model=CommandResult,
    responses=COMMAND_ERRORS,
    summary="Resume a paused trajectory",
)
async def resume(request: Request, who: Holder) -> CommandResult:
    return await send(request, "resume", who)


@router.post(
    "/motion/stop",
    response_model=CommandResult,
    responses=COMMAND_ERRORS,
    summary="Stop: hold the tip, rewind, close the run",
)
async def stop(request: Request, who: Holder) -> CommandResult:
    return await send(request, "stop", who)


@router.post(
    "/mode",
    response_model=CommandResult,
    responses=BODY_COMMAND_ERRORS,
    summary="Switch kinematic / adaptive control",
)
async def set_mode(body: ModeBody, request: Request, who: Holder) -> CommandResult:
    return await send(request, "mode", who, mode=body.mode)


@router.post(
    "/estimate/reset",
    response_model=CommandResult,
    responses=COMMAND_ERRORS,
    summary="Reset a_hat to the nominal model",
)
async def reset_estimate(request: Request, who: Holder) -> CommandResult:
    return await send(request, "reset_estimate", who)


@router.post(
    "/teleop",
    response_model=CommandResult,
    responses=BODY_COMMAND_ERRORS,
    summary="One teleop velocity sample (the controller stops after 100 ms without one)",
)
async def teleop(body: TeleopBody, request: Request, who: Holder) -> CommandResult:
    return await send(request, "teleop", who, linear=body.linear, angular=body.angular or [0.0, 0.0, 0.0],
                      axes=body.axes)


@router.post(
    "/estop",
    response_model=CommandResult,
    responses=COMMAND_ERRORS,
    summary="Emergency stop (any operator, lease or not)",
)
async def estop(request: Request, who: Operator) -> CommandResult:
    return await send(request, "estop", who)


@router.post(
    "/estop/reset",
    response_model=CommandResult,
    responses=COMMAND_ERRORS,
    summary="Release the latched e-stop (needs the lease)",
)
async def estop_reset(request: Request, who: Holder) -> CommandResult:
    return await send(request, "estop_reset", who)


@router.post(
    "/lease",
    response_model=LeaseInfo,
    responses=LEASE_ERRORS,
    summary="Take (or renew) the operator lease; 409 if held",
)
def take_lease(request: Request, who: Operator, force: bool = False) -> LeaseInfo:
    ok, holder = request.app.state.lease.acquire(who, force=force)
    if not ok and holder and (holder.startswith("no reply") or "no Zenoh session" in holder):
        raise HTTPException(503, f"lease: the controller did not answer ({holder})")
    if not ok:
        raise HTTPException(
            409, f"lease: held by {holder!r}" + ("" if who.at_least("admin") else " (an admin may force it)")
        )
    return LeaseInfo(**request.app.state.lease.info(), you=who.name)


@router.delete(
    "/lease",
    response_model=LeaseInfo,
    responses=LEASE_ERRORS,
    summary="Release the operator lease",
)
def release_lease(request: Request, who: Operator) -> LeaseInfo:
    if not request.app.state.lease.release(who):
        raise HTTPException(409, f"lease: not held by you (holder {request.app.state.lease.current()!r})")
    return LeaseInfo(**request.app.state.lease.info(), you=who.name)
