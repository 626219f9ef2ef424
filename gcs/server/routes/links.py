"""Links: list with stats, add by URL, remove, fault settings per link."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, ConfigDict, Field

from gcs.server.auth import Reader, Writer
from gcs.server.deps import Live, Station, Who
from gcs.server.live import clean
from wire.faults import MAX_DELAY_S, Faults

router = APIRouter(prefix="/api/links", tags=["links"])


class NewLink(BaseModel):
    url: str = Field(examples=["udpin:127.0.0.1:14560", "serial:/dev/ttyUSB0:57600"])
    forward: bool = False  # a watch-only output


class FaultSettings(BaseModel):
    """Finite and in range (NaN, Infinity and 1e308 are 422, named)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    loss: float = Field(0.0, ge=0, le=1)
    delay_ms: float = Field(0.0, ge=0, le=1000 * MAX_DELAY_S)
    jitter_ms: float = Field(0.0, ge=0, le=1000 * MAX_DELAY_S)
    duplicate: float = Field(0.0, ge=0, le=1)
    seed: int = Field(0, ge=0, lt=1 << 63)


def _find(station, name: str):
    for link in station.links + station.forwards:
        if name in (link.name, link.describe()):
            return link
    raise HTTPException(404, f"no link {name!r}: open are "
                        f"{[link.describe() for link in station.links + station.forwards]}")


@router.get("")
def list_links(station: Station, _: Reader) -> list[dict]:
    return clean(station.snapshot()["links"])


@router.get("/serial-ports")
def serial_ports(_: Reader) -> list[dict]:
    """The machine's serial ports, for the link picker."""
    from serial.tools import list_ports

    return [{"device": p.device, "description": p.description, "hwid": p.hwid}
            for p in list_ports.comports()]


@router.post("", status_code=201)
async def add_link(body: NewLink, station: Live, _: Writer, who: Who) -> dict:
    try:
        link = await station.add_link(body.url, body.forward)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    except OSError as exc:
        raise HTTPException(409, f"link {body.url}: cannot open: {exc}") from None
    station.fleet.event("link", 0, f"{who}: opened {link.describe()}")
    return {"name": link.describe()}


@router.delete("/{name:path}")
def remove_link(name: str, station: Live, _: Writer, who: Who) -> dict:
    link = _find(station, name)
    if link in station.links and len(station.links) == 1:
        raise HTTPException(409, "the station's last link cannot be removed")
    station.remove_link(link.name)
    station.fleet.event("link", 0, f"{who}: closed {link.describe()}")
    return {"removed": link.describe()}


@router.put("/{name:path}/faults")
def set_faults(name: str, body: FaultSettings, station: Live, _: Writer, who: Who) -> dict:
    link = _find(station, name)
    try:
        link.faults = Faults(loss=body.loss, delay_s=body.delay_ms / 1000,
                             jitter_s=body.jitter_ms / 1000, duplicate=body.duplicate,
                             seed=body.seed)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    station.fleet.event("link", 0, f"{who}: faults on {link.describe()}: {body.model_dump()}")
    return {"name": link.describe(), "faults": body.model_dump()}
