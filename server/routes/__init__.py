"""HTTP routes under ``/api/v1``: one router per resource."""

from fastapi import APIRouter

from server.routes import calibrate, commands, label, monitor, runs, stream

api_router = APIRouter(prefix="/api/v1")
for _m in (monitor, commands, stream, runs, label, calibrate):
    api_router.include_router(_m.router)

__all__ = ["api_router"]
