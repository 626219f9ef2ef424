"""Events (what happened, oldest first), current alerts, and health."""

from __future__ import annotations

from fastapi import APIRouter, Request

from gcs.server.auth import Reader
from gcs.server.deps import Station
from gcs.server.schemas import Alert

router = APIRouter(prefix="/api", tags=["events"])


@router.get("/events")
def events(station: Station, _: Reader, since: int = 0) -> dict:
    """Events numbered from the station's start; the last 1000 are kept. ``next`` is the
    number to ask ``since`` next time (it keeps counting past 1000)."""
    fleet = station.fleet
    first = fleet.events_total - len(fleet.events)
    return {"next": fleet.events_total, "first_kept": first,
            "events": [{"index": first + k, "kind": kind, "sysid": sysid, "text": text}
                       for k, (kind, sysid, text) in enumerate(fleet.events)
                       if first + k >= since]}


@router.get("/history")
def history(station: Station, _: Reader) -> dict:
    """The plots' last 10 minutes (station time), a sample a second, in flight seconds
    (``gcs.core.history``): what a dashboard opened mid-flight starts from."""
    return station.history.export()


@router.get("/alerts", response_model=list[Alert])
def current_alerts(station: Station, _: Reader) -> list[dict]:
    """The alerts the dashboard shows: raw conditions with hysteresis (``gcs.core.alerts``)."""
    return station.alert_board.shown()


@router.get("/whoami")
def whoami(role: Reader) -> dict:
    """The presented token's role: ``write`` or ``read``."""
    return {"role": role}


@router.get("/health")
def health(request: Request) -> dict:
    """Unauthenticated liveness: says nothing about the fleet."""
    st = getattr(request.app.state, "station", None)
    return {"ok": st is not None, "links_up": sum(link.up for link in st.links) if st else 0}
