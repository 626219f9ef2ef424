"""Formation: the running config and revision; validate -> diff -> apply, for a whole config
(uploaded YAML/JSON file or JSON body) or for its graph edges or gains alone.

Invalid input is 422 with each bad field's path and message (``{"problems": [{"loc", "msg"}]}``)
and nothing is sent; a refused apply (drones not connected, home moved, no valid parameter
order) is 409 with the reason; an apply that fails on a drone is rolled back (see
``gcs.core.formation_ops``) and reported with every drone's outcome.
"""

from __future__ import annotations

import asyncio
import json

import yaml
from fastapi import APIRouter, HTTPException, Request
from pydantic import BaseModel

from formation.config import ConfigError, FormationConfig, parse_config, relayable
from gcs.core.formation_ops import ApplyRefusedError, diff
from gcs.server.auth import Reader, Writer
from gcs.server.deps import Live, LiveManager, Manager, Station, Who

router = APIRouter(prefix="/api/formation", tags=["formation"])
# A config for 250 drones is ~50 kB of YAML. Larger bodies are refused from their
# Content-Length before they are read; parsing runs off the event loop (a worker thread), and a
# document of more nodes or deeper nesting than any config has is refused before validation.
MAX_CONFIG_BYTES = 256 * 1024
MULTIPART_SLACK_BYTES = 16 * 1024  # boundaries and part headers around an uploaded file
MAX_NODES = 20_000  # values in the document, aliases expanded
MAX_DEPTH = 32


def _too_large(source: str, what: str = "more than") -> HTTPException:
    return HTTPException(413, f"{source}: {what} the {MAX_CONFIG_BYTES} bytes a formation "
                         "config may take")


def _problems(exc: ConfigError) -> HTTPException:
    return HTTPException(422, {"message": f"invalid formation config {exc.source}",
                               "problems": [{"loc": p, "msg": m} for p, m in exc.problems]})


def _shape(data) -> tuple[int, int]:
    """(values, depth) of a loaded document, aliases expanded (a YAML alias bomb is small in
    memory and exponential once expanded), without recursion."""
    size: dict[int, int] = {}
    depth = 0
    stack = [(data, 1, False)]
    while stack:
        node, d, done = stack.pop()
        depth = max(depth, d)
        if depth > MAX_DEPTH:
            return size.get(id(data), 0), depth
        kids = (list(node.keys()) + list(node.values()) if isinstance(node, dict)
                else node if isinstance(node, list) else ())
        if not kids or id(node) in size:
            size.setdefault(id(node), 1)
            continue
        if done:
            size[id(node)] = 1 + sum(size.get(id(k), 1) for k in kids)
            if size[id(node)] > MAX_NODES:
                return size[id(node)], depth
        else:
            stack.append((node, d, True))
            stack.extend((k, d + 1, False) for k in kids)
    return size.get(id(data), 1), depth


def _load(raw: bytes, is_json: bool, source: str) -> FormationConfig:
    """Text -> config, in a worker thread: decode, YAML or JSON, shape limits, schema."""
    try:
        text = raw.decode()
        loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
        data = json.loads(text) if is_json else yaml.load(text, Loader=loader)
    except RecursionError:
        data = None
        nodes, depth = 0, MAX_DEPTH + 1
    except (UnicodeDecodeError, ValueError, yaml.YAMLError) as exc:
        raise HTTPException(422, {"message": f"{source}: not valid YAML or JSON",
                                  "problems": [{"loc": "", "msg": str(exc)}]}) from None
    else:
        nodes, depth = _shape(data)
    if depth > MAX_DEPTH or nodes > MAX_NODES:
        raise HTTPException(422, {"message": f"{source}: too large a document for a formation "
                                  f"config (more than {MAX_NODES} values or nested deeper "
                                  f"than {MAX_DEPTH})", "problems": []})
    try:
        return relayable(parse_config(data, source), source)
    except ConfigError as exc:
        raise _problems(exc) from None


async def _body(request: Request, source: str) -> bytes:
    """The body, refused (413) from its Content-Length, or as soon as it streams past
    ``MAX_CONFIG_BYTES`` without one, so an oversized body is never held in memory."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > MAX_CONFIG_BYTES:
        raise _too_large(source, f"{declared} bytes, more than")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_CONFIG_BYTES:
            raise _too_large(source)
        chunks.append(chunk)
    return b"".join(chunks)


async def config_from_request(request: Request) -> FormationConfig:
    """A config from a multipart upload (field ``file``), YAML text or a JSON body."""
    kind = request.headers.get("content-type", "")
    source = "body"
    if kind.startswith("multipart/form-data"):
        declared = request.headers.get("content-length", "")
        if not declared.isdigit() or int(declared) > MAX_CONFIG_BYTES + MULTIPART_SLACK_BYTES:
            raise HTTPException(413, f"upload: {declared or 'no'} Content-Length; a formation "
                                f"config may take {MAX_CONFIG_BYTES} bytes")
        form = await request.form()
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise HTTPException(422, {"message": "multipart upload needs a 'file' field",
                                      "problems": [{"loc": "file", "msg": "missing"}]})
        raw, source = await upload.read(MAX_CONFIG_BYTES + 1), upload.filename or "upload"
        if len(raw) > MAX_CONFIG_BYTES:
            raise _too_large(source)
    else:
        raw = await _body(request, source)
    return await asyncio.to_thread(_load, raw, "json" in kind, source)


def _variant(station, **changes) -> FormationConfig:
    data = station.cfg.model_dump()
    for key, value in changes.items():
        if key == "edges":
            data["graph"]["edges"] = value
        else:
            data[key] = value
    try:
        return relayable(parse_config(data, "edit"), "edit")
    except ConfigError as exc:
        raise _problems(exc) from None


async def _apply(manager, cfg, who: str, force: bool, base_revision: int | None) -> dict:
    try:
        return await manager.apply(cfg, who, force, base_revision)
    except ApplyRefusedError as exc:
        raise HTTPException(409, str(exc)) from None


@router.get("")
def current(station: Station, manager: Manager, _: Reader) -> dict:
    return {"revision": manager.revision, "pending": sorted(manager.pending),
            "config": station.cfg.model_dump(mode="json")}


# The request body of validate and apply, read by hand (limits above) but described in the
# OpenAPI schema as what it is: a config file uploaded as multipart, or the config as JSON or
# YAML text. FormationConfig's schema is added to the components by ``config_schemas``.
CONFIG_BODY = {"requestBody": {"required": True, "content": {
    "multipart/form-data": {"schema": {
        "type": "object", "required": ["file"],
        "properties": {"file": {"type": "string", "format": "binary",
                                "description": "a formation config, YAML or JSON"}}}},
    "application/json": {"schema": {"$ref": "#/components/schemas/FormationConfig"}},
    "application/yaml": {"schema": {"type": "string",
                                    "description": "a formation config as YAML text"}},
}}}


def config_schemas() -> dict[str, dict]:
    """FormationConfig and the models it uses, as OpenAPI components."""
    schema = FormationConfig.model_json_schema(ref_template="#/components/schemas/{model}")
    defs = schema.pop("$defs", {})
    return {**defs, "FormationConfig": schema}


@router.post("/validate", openapi_extra=CONFIG_BODY)
async def validate(request: Request, station: Station, _: Reader) -> dict:
    cfg = await config_from_request(request)
    return {"valid": True, "name": cfg.name, "diff": diff(station.cfg, cfg).as_dict()}


@router.post("/apply", openapi_extra=CONFIG_BODY)
async def apply(request: Request, manager: LiveManager, _: Writer, who: Who,
                force: bool = False, base_revision: int | None = None) -> dict:
    """``base_revision``: the revision the edit was made on; 409 if another is running."""
    return await _apply(manager, await config_from_request(request), who, force,
                        base_revision)


class EdgesBody(BaseModel):
    edges: list[tuple[int, int]]
    apply: bool = False  # False: validate and show the diff only
    force: bool = False
    base_revision: int | None = None  # the revision edited: 409 if another is running


class GainsBody(BaseModel):
    gains: dict  # the config's gains section (v_mps, amplitude: {...}, consensus: {...})
    apply: bool = False
    force: bool = False
    base_revision: int | None = None


@router.put("/edges")
async def edges(body: EdgesBody, station: Live, manager: LiveManager, _: Writer,
                who: Who) -> dict:
    cfg = _variant(station, edges=[list(e) for e in body.edges])
    if not body.apply:
        return {"valid": True, "diff": diff(station.cfg, cfg).as_dict()}
    return await _apply(manager, cfg, who, body.force, body.base_revision)


@router.put("/gains")
async def gains(body: GainsBody, station: Live, manager: LiveManager, _: Writer,
                who: Who) -> dict:
    cfg = _variant(station, gains=body.gains)
    if not body.apply:
        return {"valid": True, "diff": diff(station.cfg, cfg).as_dict()}
    return await _apply(manager, cfg, who, body.force, body.base_revision)
