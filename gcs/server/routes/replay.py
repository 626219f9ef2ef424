"""Replay control: show a recorded session (or an uploaded tlog) in every view, with pause,
seek and speed; back to live when it is stopped (``gcs.server.replayer``).

Only tlogs the station knows can be replayed: those indexed in its session store, and those
uploaded here (kept under ``<record dir>/uploads``); never an arbitrary path. Starting,
controlling and stopping a replay changes what every viewer sees, so they need the write
token.
"""

from __future__ import annotations

import asyncio
import re
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request
from pydantic import BaseModel, Field

from formation.config import ConfigError, parse_config
from gcs.records.replay import check_tlog
from gcs.records.store import NoSessionError
from gcs.server.auth import Reader, Writer
from gcs.server.deps import Store, Who
from gcs.server.replayer import SPEEDS, Player

router = APIRouter(prefix="/api/replay", tags=["replay"])
MAX_TLOG_BYTES = 1 << 30
TLOG_NAME = re.compile(r"^[\w.-]{1,120}\.(tlog|bin|log)$")


class StartBody(BaseModel):
    session_id: int | None = None  # a recorded session: its tlogs and its config
    upload: str | None = None  # or the name of an uploaded tlog (the live config)
    speed: float = Field(1.0, ge=SPEEDS[0], le=SPEEDS[1])
    paused: bool = False


class ControlBody(BaseModel):
    paused: bool | None = None
    speed: float | None = Field(None, ge=SPEEDS[0], le=SPEEDS[1])
    seek_s: float | None = Field(None, ge=0)


def _uploads(station) -> Path:
    if station.record_dir is None:
        raise HTTPException(404, "no record folder: uploads and sessions are off")
    return Path(station.record_dir) / "uploads"


def state(app_state) -> dict:
    player = getattr(app_state, "player", None)
    return {"active": False} if player is None else {"active": True, **player.state()}


async def stop_player(app_state) -> None:
    player, task = getattr(app_state, "player", None), getattr(app_state, "player_task", None)
    app_state.player = app_state.player_task = None
    if player is not None:
        app_state.player_stop.set()
    if task is not None:
        await task


async def start_player(app_state, player: Player, who: str) -> None:
    await stop_player(app_state)
    app_state.player_stop = stop = asyncio.Event()
    app_state.player = player
    app_state.player_task = asyncio.create_task(player.run(stop))
    app_state.station.fleet.event("replay", 0, f"{who}: replaying {player.source} "
                                  f"({player.duration_s:.0f} s)")


@router.get("")
def status(request: Request, _: Reader) -> dict:
    return state(request.app.state)


@router.get("/sources")
def sources(station: Store, _: Reader) -> dict:
    """What can be replayed: sessions with tlogs on disk, and uploaded tlogs. The session
    being recorded now is not one: its tlogs are still being written (whether it was listed
    depended on whether the store's writer thread had filed its links yet)."""
    from gcs.records.store import session_sources, sessions

    out = {"sessions": [], "uploads": []}
    if station.recorder is not None:
        for s in sessions(station.recorder.path):
            if s["id"] == station.recorder.session_id:
                continue
            tlogs, _ = session_sources(station.recorder.path, s["id"])
            if tlogs:
                out["sessions"].append({"id": s["id"], "config": s["config"],
                                        "tlogs": [t.name for t in tlogs]})
    up = _uploads(station) if station.record_dir else None
    if up is not None and up.is_dir():
        out["uploads"] = sorted(p.name for p in up.iterdir() if TLOG_NAME.match(p.name))
    return out


@router.post("", status_code=201)
async def start(body: StartBody, request: Request, station: Store, _: Writer,
                who: Who) -> dict:
    from gcs.records.store import session_sources

    if (body.session_id is None) == (body.upload is None):
        raise HTTPException(422, "give exactly one of session_id or upload")
    cfg = station.cfg
    if body.session_id is not None:
        if station.recorder is None:
            raise HTTPException(404, "the session store is off (no record folder)")
        if body.session_id == station.recorder.session_id:
            raise HTTPException(409, f"session {body.session_id} is the one being recorded "
                                "now: it can be replayed once this station has stopped")
        try:
            tlogs, raw = session_sources(station.recorder.path, body.session_id)
        except NoSessionError as exc:
            raise HTTPException(404, exc.public) from None
        if not tlogs:
            raise HTTPException(409, f"session {body.session_id} has no tlog on disk")
        if raw is not None:
            try:
                cfg = parse_config(raw, f"session {body.session_id}'s config")
            except ConfigError as exc:
                raise HTTPException(422, f"session {body.session_id}'s stored config no "
                                    f"longer validates: {exc}") from None
        source = f"session {body.session_id}"
    else:
        if not TLOG_NAME.match(body.upload or ""):
            raise HTTPException(422, f"upload {body.upload!r}: not a tlog name")
        path = _uploads(station) / body.upload
        if not path.is_file():
            raise HTTPException(404, f"no uploaded tlog {body.upload!r}")
        tlogs, source = [path], body.upload
    try:
        player = Player(cfg, tlogs, source)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    player.set_speed(body.speed)
    player.paused = body.paused
    await start_player(request.app.state, player, who)
    return state(request.app.state)


@router.post("/upload", status_code=201)
async def upload(request: Request, station: Store, _: Writer) -> dict:
    """Keep an uploaded tlog (multipart field ``file``) for replay; answers its name."""
    form = await request.form()
    f = form.get("file")
    if f is None or isinstance(f, str):
        raise HTTPException(422, "multipart upload needs a 'file' field")
    name = Path(f.filename or "upload.tlog").name
    if not TLOG_NAME.match(name):
        raise HTTPException(422, f"{name!r}: a tlog name is letters, digits, '.', '_', '-' "
                            "and ends in .tlog")
    folder = _uploads(station)
    folder.mkdir(parents=True, exist_ok=True)
    part, size = folder / f".{name}.part", 0
    try:
        with part.open("wb") as out:  # streamed: a large tlog never sits in memory whole
            while chunk := await f.read(1 << 20):
                size += len(chunk)
                if size > MAX_TLOG_BYTES:
                    raise HTTPException(413, f"{name}: larger than {MAX_TLOG_BYTES} bytes")
                out.write(chunk)
        try:  # kept only if it holds a flight
            await asyncio.to_thread(check_tlog, part, station.cfg)
        except ValueError as exc:
            raise HTTPException(422, f"{name}: {exc}") from None
        part.replace(folder / name)  # whole or not at all
    finally:
        part.unlink(missing_ok=True)
    return {"upload": name, "bytes": size}


@router.put("")
async def control(body: ControlBody, request: Request, _: Writer) -> dict:
    player = getattr(request.app.state, "player", None)
    if player is None:
        raise HTTPException(409, "no replay is shown")
    if body.speed is not None:
        player.set_speed(body.speed)
    if body.paused is not None:
        player.paused = body.paused
    if body.seek_s is not None:
        await player.seek(body.seek_s)
    return state(request.app.state)


@router.delete("")
async def stop(request: Request, station: Store, _: Writer, who: Who) -> dict:
    player = getattr(request.app.state, "player", None)
    if player is None:
        raise HTTPException(409, "no replay is shown")
    await stop_player(request.app.state)
    station.fleet.event("replay", 0, f"{who}: back to live from {player.source}")
    return state(request.app.state)
