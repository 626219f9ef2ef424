"""Formation: the running config and revision; validate -> diff -> apply, for a whole config
(uploaded YAML/JSON file or JSON body) or for its graph edges or gains alone.

Invalid input is 422 with each bad field's path and message (``{"problems": [{"loc", "msg"}]}``)
and nothing is sent; a refused apply (drones not connected, home moved, no valid parameter
order) is 409 with the reason; an apply that fails on a drone is rolled back (see
``gcs.formation_ops``) and reported with every drone's outcome.
"""

from __future__ import annotations

import json

import yaml
from fastapi import APIRouter, HTTPException, Request
from pydantic import BaseModel

from gcs.formation_ops import ApplyRefusedError, diff
from gcs.server.auth import Reader, Writer
from gcs.server.deps import Live, LiveManager, Manager, Station, Who
from sim.config import ConfigError, FormationConfig, parse_config

router = APIRouter(prefix="/api/formation", tags=["formation"])
MAX_UPLOAD_BYTES = 1 << 20


def _problems(exc: ConfigError) -> HTTPException:
    return HTTPException(422, {"message": f"invalid formation config {exc.source}",
                               "problems": [{"loc": p, "msg": m} for p, m in exc.problems]})


async def config_from_request(request: Request) -> FormationConfig:
    """A config from a multipart upload (field ``file``), YAML text or a JSON body."""
    kind = request.headers.get("content-type", "")
    source = "body"
    if kind.startswith("multipart/form-data"):
        form = await request.form()
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise HTTPException(422, {"message": "multipart upload needs a 'file' field",
                                      "problems": [{"loc": "file", "msg": "missing"}]})
        raw, source = await upload.read(MAX_UPLOAD_BYTES + 1), upload.filename or "upload"
    else:
        raw = await request.body()
    if len(raw) > MAX_UPLOAD_BYTES:
        raise HTTPException(413, f"{source}: larger than {MAX_UPLOAD_BYTES} bytes")
    try:
        text = raw.decode()
        data = json.loads(text) if "json" in kind else yaml.safe_load(text)
    except (UnicodeDecodeError, ValueError, yaml.YAMLError) as exc:
        raise HTTPException(422, {"message": f"{source}: not valid YAML or JSON",
                                  "problems": [{"loc": "", "msg": str(exc)}]}) from None
    try:
        return parse_config(data, source)
    except ConfigError as exc:
        raise _problems(exc) from None


def _variant(station, **changes) -> FormationConfig:
    data = station.cfg.model_dump()
    for key, value in changes.items():
        if key == "edges":
            data["graph"]["edges"] = value
        else:
            data[key] = value
    try:
        return parse_config(data, "edit")
    except ConfigError as exc:
        raise _problems(exc) from None


async def _apply(manager, cfg, who: str, force: bool) -> dict:
    try:
        return await manager.apply(cfg, who, force)
    except ApplyRefusedError as exc:
        raise HTTPException(409, str(exc)) from None


@router.get("")
def current(station: Station, manager: Manager, _: Reader) -> dict:
    return {"revision": manager.revision, "pending": sorted(manager.pending),
            "config": station.cfg.model_dump(mode="json")}


@router.post("/validate")
async def validate(request: Request, station: Station, _: Reader) -> dict:
    cfg = await config_from_request(request)
    return {"valid": True, "name": cfg.name, "diff": diff(station.cfg, cfg).as_dict()}


@router.post("/apply")
async def apply(request: Request, manager: LiveManager, _: Writer, who: Who,
                force: bool = False) -> dict:
    return await _apply(manager, await config_from_request(request), who, force)


class EdgesBody(BaseModel):
    edges: list[tuple[int, int]]
    apply: bool = False  # False: validate and show the diff only
    force: bool = False


class GainsBody(BaseModel):
    gains: dict  # the config's gains section (v_mps, amplitude: {...}, consensus: {...})
    apply: bool = False
    force: bool = False


@router.put("/edges")
async def edges(body: EdgesBody, station: Live, manager: LiveManager, _: Writer,
                who: Who) -> dict:
    cfg = _variant(station, edges=[list(e) for e in body.edges])
    if not body.apply:
        return {"valid": True, "diff": diff(station.cfg, cfg).as_dict()}
    return await _apply(manager, cfg, who, body.force)


@router.put("/gains")
async def gains(body: GainsBody, station: Live, manager: LiveManager, _: Writer,
                who: Who) -> dict:
    cfg = _variant(station, gains=body.gains)
    if not body.apply:
        return {"valid": True, "diff": diff(station.cfg, cfg).as_dict()}
    return await _apply(manager, cfg, who, body.force)
