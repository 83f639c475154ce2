"""viser served same-origin under ``/viser/`` with the console's auth.

``GET /viser/`` returns the packaged client (``viser/client/build/index.html``, gzip when accepted);
other ``GET /viser/<path>`` are forwarded to viser's own HTTP server on its Unix socket
(:mod:`server.scene`; TCP 127.0.0.1 only when a port is configured). ``WS /viser`` (the URL the
client derives from ``/viser/``, query string dropped, hence cookie auth, origin-checked by
:mod:`server.guard`) is pumped byte-for-byte to viser with the client's ``viser-v<version>``
subprotocol. Every route here needs a valid token or session (viewer and up).
"""

from __future__ import annotations

import asyncio
import gzip
import logging
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import Response

from server.auth import Viewer

log = logging.getLogger(__name__)
router = APIRouter(include_in_schema=False)
_INDEX: dict[str, bytes] = {}


def _index() -> tuple[bytes, bytes]:
    if not _INDEX:
        import viser

        raw = (Path(viser.__file__).parent / "client" / "build" / "index.html").read_bytes()
        _INDEX["raw"], _INDEX["gz"] = raw, gzip.compress(raw, 6)
    return _INDEX["raw"], _INDEX["gz"]


@router.get("/viser")
async def viser_redirect(_: Viewer):
    return Response(status_code=307, headers={"Location": "/viser/"})


@router.get("/viser/{path:path}")
async def viser_http(path: str, request: Request, _: Viewer):
    scene = request.app.state.scene
    if scene is None:
        raise HTTPException(503, "3D view disabled (enable_viser = False)")
    if path in ("", "index.html"):
        raw, gz = _index()
        if "gzip" in request.headers.get("accept-encoding", ""):
            return Response(
                gz, media_type="text/html", headers={"Content-Encoding": "gzip", "Vary": "Accept-Encoding"}
            )
        return Response(raw, media_type="text/html")
    if ".." in path.split("/"):
        raise HTTPException(400, "path: '..' segments are not allowed")
    import httpx

    transport = httpx.AsyncHTTPTransport(uds=scene.socket_path) if scene.socket_path else None
    base = "http://viser" if scene.socket_path else f"http://127.0.0.1:{scene.get_port()}"
    async with httpx.AsyncClient(timeout=5.0, transport=transport) as c:
        r = await c.get(f"{base}/{path}")
    return Response(r.content, status_code=r.status_code, media_type=r.headers.get("content-type"))


@router.websocket("/viser")
async def viser_ws(ws: WebSocket):
    from websockets.asyncio.client import connect, unix_connect

    app = ws.app
    if app.state.auth.from_conn(ws) is None or app.state.scene is None:
        await ws.close(code=1008)  # the client sees HTTP 403
        return
    offered = [p.strip() for p in ws.headers.get("sec-websocket-protocol", "").split(",") if p.strip()]
    scene = app.state.scene
    opts = dict(subprotocols=offered or None, max_size=None, compression=None, open_timeout=5)
    try:
        if scene.socket_path:
            up = await unix_connect(scene.socket_path, uri="ws://viser/", **opts)
        else:
            up = await connect(f"ws://127.0.0.1:{scene.get_port()}", **opts)
    except Exception as e:  # noqa: BLE001
        log.warning("viser upstream connect failed: %s", e)
        await ws.close(code=1011)
        return
    await ws.accept(subprotocol=up.subprotocol)

    async def down():  # viser -> browser
        try:
            async for msg in up:
                await (ws.send_bytes(msg) if isinstance(msg, bytes) else ws.send_text(msg))
        except WebSocketDisconnect:  # the tab closed while we sent: nothing to report
            return

    async def upward():  # browser -> viser
        while True:
            m = await ws.receive()
            if m["type"] == "websocket.disconnect":
                return
            data = m.get("bytes") if m.get("bytes") is not None else m.get("text")
            if data is not None:
                await up.send(data)

    tasks = [asyncio.create_task(down()), asyncio.create_task(upward())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        await up.close()
        try:
            await ws.close()
        except (RuntimeError, WebSocketDisconnect):  # already closed by the browser (tab closed)
            pass
