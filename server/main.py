"""App factory: ``create_app(settings)`` wires the store, the Zenoh bridge, the viser scene, the
telemetry pump, the API under ``/api/v1`` (OpenAPI docs at ``/api/v1/docs``), ``/viser/`` and the
static console at ``/``. Single worker only (viser lives in this process)."""

from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles

from server import errors, telemetry
from server.auth import COOKIE, TokenAuth, load_tokens
from server.bridge import Bridge
from server.bus_lease import ControllerLeaseView
from server.config import console_camera, console_work_area
from server.guard import Guard
from server.metrics import RequestMetrics, RouteTemplates, ServerMetrics
from server.routes import api_router
from server.routes.metrics import router as metrics_router
from server.sessions import Sessions
from server.settings import Settings
from server.store import FrameHub, StateStore
from server.trajectories import TrajectoryStore
from server.viser_proxy import router as viser_router

log = logging.getLogger(__name__)


def create_app(settings: Settings | None = None, *, bridge: Bridge | None = None) -> FastAPI:
    """Build the console app. ``bridge`` lets tests inject a fake; default opens Zenoh at startup."""
    settings = settings or Settings()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        st = app.state
        st.frames.bind(asyncio.get_running_loop())
        if st.bridge is None:
            st.bridge = Bridge(settings, st.store, st.frames)
            await asyncio.to_thread(st.bridge.open)
        if settings.enable_viser:
            from server.scene import Scene

            st.scene = await asyncio.to_thread(
                Scene, st.store, st.frames, settings.scene_hz, settings.frustum_image_hz, settings.viser_port,
                work_area=st.work_area, view=st.camera[1],
            )
        pump = asyncio.create_task(telemetry.pump(app))
        log.info(
            "console up: system %s, controller %s",
            settings.system,
            settings.zenoh_config or settings.zenoh_endpoint,
        )
        try:
            yield
        finally:
            pump.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await pump
            if st.scene is not None:
                await asyncio.to_thread(st.scene.stop)
            await asyncio.to_thread(st.bridge.close)

    app = FastAPI(
        title="fovcam console",
        version="1",
        lifespan=lifespan,
        docs_url="/api/v1/docs",
        openapi_url="/api/v1/openapi.json",
        redoc_url=None,
    )
    errors.install(app)
    st = app.state
    st.settings = settings
    st.auth = TokenAuth(
        settings.tokens if settings.tokens is not None else load_tokens(),
        Sessions(settings.session_ttl_s, settings.max_sessions),
    )
    st.lease = ControllerLeaseView(lambda: st.bridge, settings.lease_ttl_s)  # the controller holds the lease
    st.store, st.frames = StateStore(), FrameHub()
    st.bridge, st.scene = bridge, None
    st.hub, st.run_ratio = telemetry.TelemetryHub(), telemetry.RunRatio()
    st.trajectories = TrajectoryStore()
    st.camera = console_camera(settings.rig)  # the rig's (Intrinsics, ViewLimits), read once (or the paper's)
    st.work_area = console_work_area(settings.rig)  # the rig's workspace, circle and stage (or the paper's)
    st.planned_path = None  # (N, 3) [m]: the last uploaded or started trajectory, for the camera overlay
    st.metrics = ServerMetrics(app)
    app.add_middleware(Guard, settings=settings, cookie_name=COOKIE)  # inside metrics: refusals counted
    app.add_middleware(RequestMetrics, metrics=st.metrics, templates=RouteTemplates(app))
    app.include_router(api_router)
    app.include_router(metrics_router)
    app.include_router(viser_router)
    static = settings.static_dir

    @app.get("/", include_in_schema=False)
    def index(request: Request, token: str | None = None):
        if token is not None:  # login link: token -> session cookie, then the clean URL
            r = RedirectResponse("/", status_code=303)
            r.headers.update({"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"})
            who = st.auth.check(token)
            if who is not None:
                st.auth.open_session(request, r, who)
            return r
        return FileResponse(static / "index.html", headers={"Cache-Control": "no-store"})

    app.mount("/static", StaticFiles(directory=static), name="static")
    return app
