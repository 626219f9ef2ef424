"""Vehicles: list and detail (telemetry, formation status, link stats, last-seen age), in the
typed contract of ``gcs.server.schemas``."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from gcs.server.auth import Reader
from gcs.server.deps import Station
from gcs.server.schemas import VehicleDetail, VehicleState

router = APIRouter(prefix="/api/vehicles", tags=["vehicles"])


@router.get("", response_model=list[VehicleState])
def list_vehicles(station: Station, _: Reader) -> list[VehicleState]:
    return [VehicleState.model_validate(v) for v in station.snapshot()["vehicles"]]


@router.get("/{sysid}", response_model=VehicleDetail)
def vehicle(sysid: int, station: Station, _: Reader) -> VehicleDetail:
    for v in station.snapshot()["vehicles"]:
        if v["sysid"] == sysid:
            return VehicleDetail.model_validate(
                {**v, "params": dict(station.vehicles[sysid].params)})
    raise HTTPException(404, f"unknown drone {sysid}: heard {sorted(station.vehicles)}")
