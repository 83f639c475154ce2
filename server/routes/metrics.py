"""``GET /metrics``: Prometheus text exposition (any valid token: scrape with a viewer token)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response

from server.auth import Viewer
from server.metrics import CONTENT_TYPE
from server.schemas import body_200, errors

router = APIRouter(tags=["monitor"])


@router.get(
    "/metrics",
    summary="Prometheus metrics: loop timing, QP failures, rejected commands, rates, viewers",
    response_class=Response,
    responses={**body_200("text/plain", fmt=None), **errors(401)},
)
def metrics(request: Request, _: Viewer) -> Response:
    return Response(request.app.state.metrics.render(), media_type=CONTENT_TYPE)
