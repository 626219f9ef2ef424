"""Dependencies shared by the routers, as ``Annotated`` aliases.

``Station`` is the station the views show: the live one, or a replay's while one is shown
(``gcs.server.replayer``). ``Live`` and ``LiveManager`` are for routes that act on the fleet:
they are the live station's, and answer 409 while a replay is shown, so nothing is ever
commanded from a view of the past. ``Store`` is the live station (its session store),
whatever is shown.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request

from gcs.core.formation_ops import FormationManager
from gcs.core.station import Station as StationCore
from gcs.server.auth import require_write


def view(app_state) -> StationCore:
    player = getattr(app_state, "player", None)
    return player.station if player is not None else app_state.station


def get_station(request: Request) -> StationCore:
    return view(request.app.state)


def get_store(request: Request) -> StationCore:
    return request.app.state.station


def _refuse_during_replay(request: Request) -> None:
    require_write(request)  # who may not write learns nothing about what is shown
    player = getattr(request.app.state, "player", None)
    if player is not None:
        raise HTTPException(409, f"the dashboard is showing a replay of {player.source}: stop "
                            "it (DELETE /api/replay) to act on the live fleet")


def get_live(request: Request) -> StationCore:
    _refuse_during_replay(request)
    return request.app.state.station


def get_manager(request: Request) -> FormationManager:
    return request.app.state.manager


def get_live_manager(request: Request) -> FormationManager:
    _refuse_during_replay(request)
    return request.app.state.manager


def who(request: Request) -> str:
    """Who asked, for the event log: the write token's holder ("operator", the only role
    that may write) and the client's address."""
    host = request.client.host if request.client else "?"
    return f"operator@{host}"


Station = Annotated[StationCore, Depends(get_station)]
Store = Annotated[StationCore, Depends(get_store)]
Live = Annotated[StationCore, Depends(get_live)]
Manager = Annotated[FormationManager, Depends(get_manager)]
LiveManager = Annotated[FormationManager, Depends(get_live_manager)]
Who = Annotated[str, Depends(who)]
