"""Streams: MJPEG camera (latest frame wins), the latest JPEG, and the telemetry/teleop WebSocket.

WebSocket ``/api/v1/ws`` (cookie or ``Authorization: Bearer``): the server pushes one JSON
``telemetry`` message per 1/telemetry_hz s (≤ 30 Hz). The client may send
``{"type": "teleop", "linear": [vx, vy, vz] [m/s], "angular": [tilt_x, tilt_y, spin] [rad/s], "axes":
"world" | "camera"}`` (the drill rates: server.schemas.TeleopBody; lease holder
only; forwarded to the controller, whose 100 ms deadman stops motion when they stop),
``{"type": "estop"}`` (any operator) and ``{"type": "ping"}`` (renews the caller's lease).
``/api/v1/ws?telemetry=0`` is the same socket without the telemetry push (the console's teleop
worker, server/static/js/teleop_worker.js, sends on one of its own).
"""

from __future__ import annotations

import asyncio
import json
import logging

from fastapi import APIRouter, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import Response, StreamingResponse
from pydantic import ValidationError as ModelError

from controller.runtime.commands import payload
from server.auth import Viewer
from server.errors import clean
from server.routes.commands import command_outcome
from server.schemas import TeleopBody, body_200, errors

log = logging.getLogger(__name__)
router = APIRouter(tags=["streams"])
BOUNDARY = "fovcamframe"


class CountedStream(StreamingResponse):
    """A StreamingResponse that counts itself in ``metrics.mjpeg_clients`` while it is being sent."""

    def __init__(self, metrics, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.metrics = metrics

    async def __call__(self, scope, receive, send) -> None:
        self.metrics.mjpeg_clients += 1
        try:
            await super().__call__(scope, receive, send)
        finally:
            self.metrics.mjpeg_clients -= 1


@router.get(
    "/camera.mjpeg",
    summary="Camera as MJPEG (multipart/x-mixed-replace), newest frame wins",
    response_class=StreamingResponse,
    responses={**body_200("multipart/x-mixed-replace"), **errors(401)},
)
async def camera_mjpeg(request: Request, _: Viewer) -> StreamingResponse:
    frames = request.app.state.frames

    async def gen():
        seq = -1
        while True:
            if not await frames.wait_new(seq, 2.0):
                if await request.is_disconnected():
                    return
                continue
            jpg, seq = frames.jpeg, frames.seq
            yield (
                b"--"
                + BOUNDARY.encode()
                + b"\r\nContent-Type: image/jpeg\r\nContent-Length: "
                + str(len(jpg)).encode()
                + b"\r\n\r\n"
                + jpg
                + b"\r\n"
            )

    return CountedStream(
        request.app.state.metrics,
        gen(),
        media_type=f"multipart/x-mixed-replace; boundary={BOUNDARY}",
        headers={"Cache-Control": "no-store"},
    )


@router.get(
    "/camera/latest.jpg",
    summary="The newest camera frame as one JPEG",
    response_class=Response,
    responses={**body_200("image/jpeg"), **errors(401, 404)},
)
def camera_latest(request: Request, _: Viewer) -> Response:
    fr = request.app.state.frames
    if fr.jpeg is None:
        raise HTTPException(404, "camera: no frame received yet")
    return Response(
        fr.jpeg, media_type="image/jpeg", headers={"Cache-Control": "no-store", "X-Frame-Seq": str(fr.seq)}
    )


@router.websocket("/ws")
async def telemetry_ws(ws: WebSocket):
    app = ws.app
    who = app.state.auth.from_conn(ws)
    if who is None:
        await ws.close(code=1008)
        return
    await ws.accept()
    # ?telemetry=0: a command-only socket (the page's teleop worker), no telemetry broadcast
    q = app.state.hub.add() if ws.query_params.get("telemetry") != "0" else asyncio.Queue()
    pending: set[asyncio.Task] = set()

    async def sender():
        while True:
            await ws.send_text(await q.get())

    async def command(name: str, **fields):
        sender = app.state.lease.sender(who) if hasattr(app.state.lease, "sender") else None
        reply = await asyncio.to_thread(app.state.bridge.command, name, payload(name, **fields), sender)
        app.state.metrics.command(name, command_outcome(reply))
        if not reply.accepted:
            await ws.send_text(json.dumps({"type": "error", "command": name, "reason": reply.reason}))

    send_task = asyncio.create_task(sender())
    try:
        while True:
            raw = await ws.receive_text()
            try:
                msg = json.loads(raw)
                kind = msg.get("type")
            except (ValueError, AttributeError):
                await ws.send_text(json.dumps({"type": "error", "reason": "message: not a JSON object"}))
                continue
            lease = app.state.lease
            if kind == "ping":
                lease.renew(who)
            elif kind == "estop" and who.at_least("operator"):
                t = asyncio.create_task(command("estop"))
                pending.add(t)
                t.add_done_callback(pending.discard)
            elif kind == "teleop":
                if lease.current() != who.name:
                    await ws.send_text(
                        json.dumps(
                            {
                                "type": "error",
                                "command": "teleop",
                                "reason": "lease: teleop needs the operator lease",
                            }
                        )
                    )
                    continue
                lease.renew(who)
                try:  # the same limits as POST /teleop, the field named
                    tb = TeleopBody.model_validate({k: msg[k] for k in ("linear", "angular", "axes") if k in msg})
                except ModelError as e:
                    reason = "; ".join(x["msg"] for x in clean(e.errors()))
                    await ws.send_text(json.dumps({"type": "error", "command": "teleop", "reason": reason}))
                    continue
                lin, ang = tb.linear, tb.angular or [0.0, 0.0, 0.0]
                if len(pending) < 4 or not any(lin):  # drop stale teleop when the controller lags; never a stop
                    t = asyncio.create_task(command("teleop", linear=lin, angular=ang, axes=tb.axes))
                    pending.add(t)
                    t.add_done_callback(pending.discard)
            else:
                await ws.send_text(
                    json.dumps({"type": "error", "reason": f"type: {kind!r} not allowed for role {who.role}"})
                )
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        send_task.cancel()
        app.state.hub.remove(q)
