"""Vehicles: list and detail (telemetry, formation status, link stats, last-seen age)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from gcs.server.auth import Reader
from gcs.server.deps import Station
from gcs.server.live import clean

router = APIRouter(prefix="/api/vehicles", tags=["vehicles"])


@router.get("")
def list_vehicles(station: Station, _: Reader) -> list[dict]:
    return clean(station.snapshot()["vehicles"])


@router.get("/{sysid}")
def vehicle(sysid: int, station: Station, _: Reader) -> dict:
    for v in station.snapshot()["vehicles"]:
        if v["sysid"] == sysid:
            v["params"] = dict(station.vehicles[sysid].params)
            return clean(v)
    raise HTTPException(404, f"unknown drone {sysid}: heard {sorted(station.vehicles)}")
