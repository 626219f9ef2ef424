"""viser behind the station's auth: its bundled client at ``/viser/``, its WebSocket proxied
at ``/viser/ws`` (forwarding the ``viser-v<version>`` subprotocol), both needing a token.

The viser client connects to the WebSocket named by its ``websocket`` query parameter (else to
the page's own URL, without the query): ``/viser/?token=T`` redirects once to add
``websocket=<ws URL of /viser/ws?token=T>``. Client-to-viser messages are decoded just enough
to read their type (msgpack, with msgspec as viser does) and share-tunnel requests are dropped
and counted: viser would otherwise open a public tunnel for any client that asks.
"""

from __future__ import annotations

import asyncio
import contextlib
from pathlib import Path
from urllib.parse import quote

from fastapi import APIRouter, HTTPException, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, RedirectResponse

from gcs.server.auth import Reader, role_of, websocket_role

router = APIRouter(tags=["viser"])
REFUSED_TYPES = {"ShareUrlRequest", "ShareUrlDisconnect"}


def client_build() -> Path:
    import viser

    return Path(viser.__file__).resolve().parent / "client" / "build"


@router.get("/viser", include_in_schema=False)
@router.get("/viser/", include_in_schema=False)
def viser_page(request: Request):
    token = request.query_params.get("token")
    if role_of(request.app.state.settings, token) is None:
        raise HTTPException(401, "a valid token is required: /viser/?token=<TOKEN>")
    if "websocket" not in request.query_params:
        scheme = "wss" if request.url.scheme == "https" else "ws"
        ws = f"{scheme}://{request.url.netloc}/viser/ws?token={quote(token)}"
        return RedirectResponse(f"/viser/?token={quote(token)}&websocket={quote(ws, safe='')}",
                                status_code=307)
    return FileResponse(client_build() / "index.html")


@router.get("/api/scene")
def scene_stats(request: Request, _: Reader) -> dict:
    scene = getattr(request.app.state, "scene", None)
    if scene is None:
        raise HTTPException(404, "the viser scene is off (settings.viser)")
    return {**scene.stats(), "proxied": request.app.state.viser_proxy_stats}


@router.websocket("/viser/ws")
async def viser_socket(ws: WebSocket) -> None:
    import msgspec
    import websockets

    state = ws.app.state
    if websocket_role(ws) is None:
        await ws.close(code=4401, reason="a valid token is required")
        return
    scene = getattr(state, "scene", None)
    asked = [p for p in ws.scope.get("subprotocols", []) if p.startswith("viser-v")]
    if scene is None or not asked:
        await ws.close(code=4404, reason="no viser scene, or not a viser client")
        return
    stats = state.viser_proxy_stats
    upstream = await websockets.connect(f"ws://127.0.0.1:{scene.port}", subprotocols=asked,
                                        max_size=50 * 1024 * 1024, compression=None)
    await ws.accept(subprotocol=upstream.subprotocol)
    stats["clients"] += 1

    async def to_viser() -> None:
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
            data = msg.get("bytes")
            if data is None:
                continue
            try:
                kind = msgspec.msgpack.decode(data).get("type")
            except (msgspec.DecodeError, AttributeError):
                kind = None
            if kind in REFUSED_TYPES:
                stats["refused_share"] += 1
                continue
            await upstream.send(data)

    async def to_client() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await ws.send_bytes(data)
            else:
                await ws.send_text(data)

    tasks = [asyncio.create_task(to_viser()), asyncio.create_task(to_client())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        await upstream.close()
        stats["clients"] -= 1
        with contextlib.suppress(RuntimeError, WebSocketDisconnect):
            await ws.close()
