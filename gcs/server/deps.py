"""Dependencies shared by the routers, as ``Annotated`` aliases."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from gcs.formation_ops import FormationManager
from gcs.station import Station as StationCore


def get_station(request: Request) -> StationCore:
    return request.app.state.station


def get_manager(request: Request) -> FormationManager:
    return request.app.state.manager


def who(request: Request) -> str:
    """Who asked, for the event log: the write token's holder ("operator", the only role
    that may write) and the client's address."""
    host = request.client.host if request.client else "?"
    return f"operator@{host}"


Station = Annotated[StationCore, Depends(get_station)]
Manager = Annotated[FormationManager, Depends(get_manager)]
Who = Annotated[str, Depends(who)]
