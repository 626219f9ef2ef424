"""Events (what happened, oldest first), current alerts, and health."""

from __future__ import annotations

from fastapi import APIRouter, Request

from gcs.alerts import alerts
from gcs.server.auth import Reader
from gcs.server.deps import Station

router = APIRouter(prefix="/api", tags=["events"])


@router.get("/events")
def events(station: Station, _: Reader, since: int = 0) -> dict:
    ev = station.fleet.events
    return {"next": len(ev), "events": [{"index": k, "kind": kind, "sysid": sysid, "text": text}
                                        for k, (kind, sysid, text) in enumerate(ev)
                                        if k >= since]}


@router.get("/alerts")
def current_alerts(station: Station, _: Reader) -> list[dict]:
    return alerts(station)


@router.get("/whoami")
def whoami(role: Reader) -> dict:
    """The presented token's role: ``write`` or ``read``."""
    return {"role": role}


@router.get("/health")
def health(request: Request) -> dict:
    """Unauthenticated liveness: says nothing about the fleet."""
    st = getattr(request.app.state, "station", None)
    return {"ok": st is not None, "links_up": sum(link.up for link in st.links) if st else 0}
