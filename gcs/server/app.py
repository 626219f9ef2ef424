"""The operator's station as a web app: FastAPI on uvicorn (one worker), the station core in
its lifespan.

Lifespan, under one TaskGroup: open the links and run the station core (relay, monitor), the
live stream, the pending-assignment service and, for ``fgcs demo``, a simulated swarm as a
subprocess on loopback; on shutdown all of it stops and the links close (tlogs flushed,
signing timestamps persisted).

Routes: ``/api/...`` (one router per resource, OpenAPI at ``/docs``), ``/ws`` (live state),
``/`` the dashboard's static files (``web/``, every asset vendored: it works offline). Every
route but ``/api/health`` and the static files needs a token; writes need the write token.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import queue
import subprocess
import sys
import threading
import time
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, WebSocket
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from formation.config import load_config
from gcs.core.formation_ops import FormationManager
from gcs.core.station import Station
from gcs.server import viser_proxy
from gcs.server.auth import websocket_role
from gcs.server.live import LiveHub
from gcs.server.mapview import check_basemap
from gcs.server.palette import DRONE_COLOURS
from gcs.server.routes import (
    commands,
    events,
    formation,
    links,
    maps,
    replay,
    sessions,
    swarm,
    sweeps,
    vehicles,
)
from gcs.server.routes.swarm import stop_process
from gcs.server.settings import Settings
from wire.loop import settled_heap
from wire.messages import Flags


def _swarm_process(settings: Settings, port: int) -> subprocess.Popen:
    """``fgcs demo``'s swarm. Its errors go to the station's stderr: a pipe nobody read held
    them from the operator, would have stalled the swarm once full (64 KiB), and was left
    unclosed at exit (a ResourceWarning on every stop)."""
    return subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "sim", "swarm", str(settings.config_path), "--gcs",
         f"udp:127.0.0.1:{port}", "--speedup", f"{settings.demo_speedup:g}",
         "--duration", "1e6"], stdout=subprocess.DEVNULL)


class StatusPrinter:
    """``fgcs station``'s status line a second on stdout, for ``serve`` and ``demo``. Written
    by a daemon thread through a one-line slot: a reader that does not read (a pipe nobody
    drains) drops lines, never stalls the station's loop or its exit."""

    def __init__(self) -> None:
        self._slot: queue.Queue[str] = queue.Queue(maxsize=1)
        threading.Thread(target=self._write, daemon=True, name="fgcs-status").start()

    def _write(self) -> None:
        while True:
            line = self._slot.get()
            with contextlib.suppress(OSError, ValueError):
                print(line, flush=True)

    def say(self, line: str) -> None:
        with contextlib.suppress(queue.Full):
            self._slot.put_nowait(line)

    async def run(self, station: Station, stop: asyncio.Event) -> None:
        start = time.monotonic()
        while not stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), 1.0)
            self.say(station.status_line(time.monotonic() - start))


async def _pending_loop(manager: FormationManager, stop: asyncio.Event) -> None:
    while not stop.is_set():
        await manager.serve_pending()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(stop.wait(), 1.0)


def basemap_path(s: Settings, cfg) -> Path | None:
    """``--basemap``, else the config's ``station.basemap`` (relative to the config file),
    checked to be a raster PMTiles v3 file (ValueError naming what is wrong)."""
    if s.basemap is not None:
        path = Path(s.basemap)
    elif cfg.station.basemap:
        path = Path(s.config_path).parent / cfg.station.basemap
    else:
        return None
    check_basemap(path)
    return path


@asynccontextmanager
async def lifespan(app: FastAPI):
    s: Settings = app.state.settings
    cfg = load_config(s.config_path)
    app.state.basemap = basemap_path(s, cfg)
    links = s.links if s.links is not None else cfg.station.links
    forwards = s.forwards if s.forwards is not None else cfg.station.forwards
    station = Station(cfg, links, s.relay_hz or cfg.station.relay_hz, sysid=cfg.station.sysid,
                      lost_after_s=cfg.station.lost_after_s, record_dir=s.record_dir,
                      forwards=forwards,
                      db_path=Path(s.record_dir) / "sessions.sqlite" if s.record_dir else None)
    bound = await station.start()
    app.state.station = station
    app.state.manager = FormationManager(station)
    app.state.hub = hub = LiveHub()
    app.state.bound = bound
    stop = asyncio.Event()
    swarm = _swarm_process(s, bound[1]) if s.demo_swarm else None
    app.state.viser_proxy_stats = {"clients": 0, "refused_share": 0, "refused_read_only": 0}
    app.state.scene = scene = None
    app.state.player = app.state.player_task = None
    if s.replay:  # fgcs replay --serve: the app opens on the replay
        from gcs.server.replayer import Player

        player = Player(cfg, s.replay, s.replay[0].name)
        player.set_speed(s.replay_speed)
        await replay.start_player(app.state, player, "start")
    if s.viser:
        from gcs.server.scene import Scene, run_scene

        app.state.scene = scene = Scene(app.state, asyncio.get_running_loop())
    try:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(station.run(stop))
            tg.create_task(hub.run(app.state, s.live_hz, stop))
            tg.create_task(_pending_loop(app.state.manager, stop))
            if s.status_lines:
                tg.create_task(StatusPrinter().run(station, stop))
            from airborne.stock.serve import hosted

            app.state.agents = hosted(cfg, bound) if bound[1] else []
            for agent in app.state.agents:  # stock autopilots of the config with a url
                tg.create_task(agent.run(stop))
            if scene is not None:
                tg.create_task(run_scene(scene, s.scene_hz, stop))
            try:
                with settled_heap():
                    yield
            finally:
                stop.set()
                await replay.stop_player(app.state)
    finally:
        for proc in (swarm, getattr(app.state, "swarm_proc", None)):
            if proc is not None and proc.poll() is None:
                stop_process(proc)
        if scene is not None:
            scene.stop()
        station.close()


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    app = FastAPI(title="formation-gcs", lifespan=lifespan,
                  description="Ground station for fixed-wing formation flight without speed "
                  "control. Every route but /api/health needs a token (Authorization: Bearer "
                  "<TOKEN> or ?token=); writes need the write token.")
    app.state.settings = settings
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                           allow_methods=["*"], allow_headers=["Authorization", "Content-Type"])
    for r in (vehicles, links, formation, commands, events, swarm, sessions, sweeps, replay,
              maps, viser_proxy):
        app.include_router(r.router)

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version,
                                 description=app.description, routes=app.routes)
            schema.setdefault("components", {}).setdefault("schemas", {}).update(
                formation.config_schemas())
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi

    @app.exception_handler(RequestValidationError)
    async def invalid_request(_request, exc: RequestValidationError) -> JSONResponse:
        # FastAPI's own handler echoes each bad input, and a NaN or Infinity in the body
        # cannot be written as JSON: it answered 500. Name the field and the rule only.
        return JSONResponse(status_code=422, content={"detail": [
            {"type": e.get("type"), "loc": list(e.get("loc", ())), "msg": e.get("msg")}
            for e in exc.errors()]})

    @app.websocket("/ws")
    async def live(ws: WebSocket) -> None:
        if websocket_role(ws) is None:
            await ws.close(code=4401, reason="a valid token is required")
            return
        await ws.accept()
        await app.state.hub.serve(ws)

    web = Path(settings.web_dir)

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(web / "index.html")

    @app.get("/flags.js", include_in_schema=False)
    def flags_js() -> Response:
        """FORMATION_STATUS flag bits for the dashboard, from the dialect (one source)."""
        return Response(FLAGS_JS, media_type="text/javascript")

    app.mount("/static", StaticFiles(directory=web), name="static")
    return app


FLAGS_JS = ("// FORMATION_STATUS.flags bits, from wire.messages.Flags\nconst FLAGS = Object.freeze("
            + json.dumps({k: v for k, v in vars(Flags).items() if k.isupper()}) + ");\n"
            "// one colour per drone in every view (gcs.server.palette)\n"
            "const DRONE_COLOURS = Object.freeze(" + json.dumps(list(DRONE_COLOURS)) + ");\n")
