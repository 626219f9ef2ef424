"""The dashboard's 2D map: its GeoJSON (``gcs.server.mapview``) and the offline basemap.

``GET /api/basemap`` serves the ``--basemap`` PMTiles file whole or by byte range (Starlette's
FileResponse answers ``Range`` with 206), as the pmtiles reader in the page asks for it: a
header, a directory, then each tile, never the whole file.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse

from gcs.server.auth import Reader
from gcs.server.deps import Station
from gcs.server.mapview import map_state

router = APIRouter(prefix="/api", tags=["map"])


@router.get("/map")
def map_data(request: Request, station: Station, _: Reader) -> dict:
    return map_state(station, basemap=getattr(request.app.state, "basemap", None) is not None)


@router.get("/basemap")
def basemap(request: Request, _: Reader) -> FileResponse:
    path = getattr(request.app.state, "basemap", None)
    if path is None:
        raise HTTPException(404, "no basemap: start the server with --basemap FILE.pmtiles "
                            "(or station.basemap in the config)")
    return FileResponse(path, media_type="application/octet-stream",
                        headers={"Cache-Control": "no-cache"})
