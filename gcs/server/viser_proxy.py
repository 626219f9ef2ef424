"""viser behind the station's auth: its bundled client at ``/viser/``, its WebSocket proxied
at ``/viser/ws`` (forwarding the ``viser-v<version>`` subprotocol), both needing a token.

The viser client connects to the WebSocket named by its ``websocket`` query parameter (else to
the page's own URL, without the query): ``/viser/?token=T`` redirects once to add
``websocket=<ws URL of /viser/ws?token=T>``. Client-to-viser messages are decoded just enough
to read their type (msgpack, with msgspec as viser does) and share-tunnel requests are dropped
and counted: viser would otherwise open a public tunnel for any client that asks.

Nothing but this proxy may reach viser. Its port is on 127.0.0.1 only, and every request to it
(its HTTP pages and its WebSocket) must carry a per-run secret that only the proxy adds
(``guarded_viser``); without it viser answers 403, so another local user or a browser tab on
the same machine cannot stream the scene or press its buttons. A read-only viewer's messages
to viser are limited to ``READ_ONLY_TYPES`` (the camera): its GUI clicks, edits and gizmo drags
never reach viser's callbacks (counted as ``refused_read_only``), and what viser sends it is
rewritten (``read_only_window``) so that every control and gizmo shows disabled: the viewer
sees it cannot act rather than clicks and sees nothing happen.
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
READ_ONLY_TYPES = {"ViewerCameraMessage"}  # all a read token may send to viser
SECRET_HEADER = "X-Fgcs-Proxy-Secret"


def guarded_viser(**kw):
    """A ``viser.ViserServer`` that refuses every request without this run's secret: returns
    (server, secret). viser has no auth hook, so its websockets ``serve`` call is given a
    ``process_request`` that checks the secret before viser's own. Raises ``RuntimeError``
    (and stops the server) if the check could not be installed, rather than serve unguarded."""
    import http
    import io
    import secrets

    import viser
    import websockets.asyncio.server as ws_server
    from websockets.datastructures import Headers
    from websockets.http11 import Response

    secret = secrets.token_urlsafe(32)
    original, installed = ws_server.serve, []

    def serve(*args, process_request=None, **kwargs):
        def guard(connection, request):
            if not secrets.compare_digest(request.headers.get(SECRET_HEADER, ""), secret):
                return Response(http.HTTPStatus.FORBIDDEN, "Forbidden", Headers(),
                                b"only the formation-gcs station may connect here\n")
            return process_request(connection, request) if process_request else None
        installed.append(True)
        return original(*args, process_request=guard, **kwargs)

    ws_server.serve = serve
    try:  # viser prints its address whatever ``verbose`` says: never show it
        with contextlib.redirect_stdout(io.StringIO()):
            server = viser.ViserServer(**kw)
    finally:
        ws_server.serve = original
    if not installed:
        server.stop()
        raise RuntimeError("viser's server could not be guarded (its websockets serve call "
                           "changed): refusing to run it unguarded")
    return server, secret


DISABLE_KEYS = ("disable_axes", "disable_sliders", "disable_rotations")  # a gizmo's


def _disable(props: dict) -> bool:
    changed = False
    if "disabled" in props and props["disabled"] is not True:
        props["disabled"] = changed = True
    for key in DISABLE_KEYS:
        if key in props and props[key] is not True:
            props[key] = changed = True
    return changed


def read_only_window(frame: bytes) -> bytes:
    """viser's server-to-client frame with every GUI control and gizmo disabled: the props of
    each added element and each property update. The frame is ``[8 B inner size][8 B
    compressed size][zstd(msgpack {messages, ...})]``, padding to 8 bytes, then the raw
    buffers; only the msgpack part is rewritten, the buffers are carried over as they were
    (their offsets, relative to an 8-byte-aligned start, do not change)."""
    import msgspec
    import zstandard

    size = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + size],
                                                    max_output_size=int.from_bytes(frame[:8],
                                                                                   "little"))
    window = msgspec.msgpack.decode(inner)
    changed = False
    for m in window.get("messages", ()):
        for key in ("props", "updates"):
            if isinstance(m.get(key), dict):
                changed |= _disable(m[key])
    if not changed:
        return frame
    inner = msgspec.msgpack.encode(window)
    packed = zstandard.ZstdCompressor(level=1).compress(inner)
    start = 16 + size
    buffers = frame[start + (8 - start % 8) % 8:]
    head = len(inner).to_bytes(8, "little") + len(packed).to_bytes(8, "little") + packed
    return head + b"\0" * ((8 - len(head) % 8) % 8) + buffers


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
    role = websocket_role(ws)
    if role is None:
        await ws.close(code=4401, reason="a valid token is required")
        return
    scene = getattr(state, "scene", None)
    asked = [p for p in ws.scope.get("subprotocols", []) if p.startswith("viser-v")]
    if scene is None or not asked:
        await ws.close(code=4404, reason="no viser scene, or not a viser client")
        return
    stats = state.viser_proxy_stats
    upstream = await websockets.connect(f"ws://127.0.0.1:{scene.port}", subprotocols=asked,
                                        max_size=50 * 1024 * 1024, compression=None,
                                        additional_headers={SECRET_HEADER: scene.secret})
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
            if role != "write" and kind not in READ_ONLY_TYPES:
                stats["refused_read_only"] += 1
                continue
            await upstream.send(data)

    async def to_client() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await ws.send_bytes(data if role == "write" else read_only_window(data))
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
