"""Commands to drones, each with its own answer (acked / refused / timed out)."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel

from airborne.stock.mapping import ARDUPLANE_MODES
from gcs.server.auth import Writer
from gcs.server.deps import Live, Who
from wire import formation_dialect as mavlink
from wire.messages import AGENT_COMPID

router = APIRouter(prefix="/api/commands", tags=["commands"])


class EngageBody(BaseModel):
    engage: bool
    sysids: list[int] | None = None  # None: every drone of the config


@router.post("/engage")
async def engage(body: EngageBody, station: Live, _: Writer, who: Who) -> dict:
    targets = body.sysids if body.sysids is not None else station.cfg.ids
    results = await asyncio.gather(*(station.requests.command(
        i, mavlink.MAV_CMD_FORMATION_ENGAGE, (1.0 if body.engage else 0.0,),
        compid=AGENT_COMPID) for i in targets))
    verb = "engage" if body.engage else "disengage"
    station.fleet.event("command", 0, f"{who}: {verb} {targets}: "
                         + ", ".join(f"{r.sysid} {r.state}" for r in results))
    return {"command": verb, "results": {str(r.sysid): {"state": r.state, "reason": r.reason}
                                         for r in results}}


class ModeBody(BaseModel):
    mode: str  # an ArduPlane mode name: GUIDED, LOITER, RTL, FLY_BY_WIRE_A, ...
    sysids: list[int] | None = None  # None: every drone of the config


@router.post("/mode")
async def set_mode(body: ModeBody, station: Live, _: Writer, who: Who) -> dict:
    """MAV_CMD_DO_SET_MODE to each autopilot (component 1; a stock drone's agent routes it)."""
    mode = ARDUPLANE_MODES.get(body.mode.upper())
    if mode is None:
        raise HTTPException(422, f"mode {body.mode!r}: expected one of "
                            f"{', '.join(ARDUPLANE_MODES)}")
    targets = body.sysids if body.sysids is not None else station.cfg.ids
    results = await asyncio.gather(*(station.requests.command(
        i, mavlink.MAV_CMD_DO_SET_MODE, (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode))
        for i in targets))
    station.fleet.event("command", 0, f"{who}: mode {body.mode.upper()} {targets}: "
                        + ", ".join(f"{r.sysid} {r.state}" for r in results))
    return {"command": f"mode {body.mode.upper()}",
            "results": {str(r.sysid): {"state": r.state, "reason": r.reason} for r in results}}
