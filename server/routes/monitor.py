"""Read-only routes (any role): state, params, events, config, health, who am I; login/logout (cookie)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import JSONResponse

from server.auth import Viewer
from server.config import wire_config, workspace_info
from server.schemas import (
    ConfigOut,
    EventOut,
    Health,
    LeaseInfo,
    LoginBody,
    LogoutOut,
    Me,
    ParamsOut,
    Telemetry,
    WorkspaceInfo,
    errors,
)
from server.telemetry import health as health_dict
from server.telemetry import snapshot

router = APIRouter(tags=["monitor"])


@router.get(
    "/state",
    response_model=Telemetry,
    responses=errors(401),
    summary="Latest controller state + liveliness (same content as one WS telemetry message)",
)
def get_state(request: Request, _: Viewer) -> dict:
    return snapshot(request.app)


@router.get(
    "/params",
    response_model=ParamsOut,
    responses=errors(401, 404),
    summary="Latest parameter estimate a_hat (88,) and, in sim, its error norms",
)
def get_params(request: Request, _: Viewer) -> dict:
    st = request.app.state.store
    p = st.get("params")
    if p is None:
        raise HTTPException(404, "params: nothing received from the controller yet")
    return {"t": p.t, "a_hat": p.a_hat, "error": p.error, "age_s": st.age("params")}


@router.get(
    "/events",
    response_model=list[EventOut],
    responses=errors(401),
    summary="Recent controller events (faults, mode and motion changes), oldest first; n clamped to [1, 500]",
)
def get_events(request: Request, _: Viewer, n: int = 100) -> list[dict]:
    return request.app.state.store.recent_events(max(1, min(n, 500)))


@router.get(
    "/config",
    response_model=ConfigOut,
    responses=errors(401),
    summary="The page's constants: θ_safe, image and real-FoV size [px], focus, speed caps, workspace",
)
def get_config(request: Request, _: Viewer) -> dict:
    s = request.app.state.store.get("state")
    rate = round(1.0 / s.period_s, 1) if s is not None and s.period_s > 0 else None
    st = request.app.state
    return wire_config(rate, st.camera, st.work_area.workspace)


@router.get(
    "/workspace",
    response_model=WorkspaceInfo,
    responses=errors(401),
    summary="The tip workspace (world frame [m]), the speed and acceleration caps, and the current tip",
)
def get_workspace(request: Request, _: Viewer) -> dict:
    s = request.app.state.store.get("state")
    return workspace_info(None if s is None else s.tip_position_est, request.app.state.work_area.workspace)


@router.get(
    "/health",
    response_model=Health,
    summary="Controller liveliness, last state age [s], loop overruns, tracker rate [Hz] (no token needed)",
)
def get_health(request: Request) -> dict:
    return health_dict(request.app)


@router.get("/me", response_model=Me, responses=errors(401), summary="Your name, role and the lease holder")
def me(request: Request, who: Viewer) -> Me:
    return Me(name=who.name, role=who.role, lease=LeaseInfo(**request.app.state.lease.info(), you=who.name))


@router.post(
    "/login",
    response_model=Me,
    responses=errors(400, 401),
    summary="Exchange a token for a server-side session (HttpOnly cookie with the session id)",
)
def login(body: LoginBody, request: Request) -> JSONResponse:
    auth = request.app.state.auth
    who = auth.check(body.token)
    if who is None:
        raise HTTPException(401, "token: not valid")
    me = Me(name=who.name, role=who.role, lease=LeaseInfo(**request.app.state.lease.info(), you=who.name))
    r = JSONResponse(me.model_dump())
    auth.open_session(request, r, who)
    return r


@router.post(
    "/logout",
    response_model=LogoutOut,
    summary="Revoke this browser's session server-side and clear its cookie",
)
def logout(request: Request) -> JSONResponse:
    r = JSONResponse({"ok": True})
    request.app.state.auth.close_session(request, r)
    return r
