"""Recorded sessions: list, report (self-contained HTML), export of the 2 Hz status."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse, HTMLResponse
from starlette.background import BackgroundTask

from gcs.records.store import NoSessionError
from gcs.server.auth import Reader
from gcs.server.deps import Store

router = APIRouter(prefix="/api/sessions", tags=["sessions"])


def _db(station) -> Path:
    if station.recorder is None:
        raise HTTPException(404, "the session store is off (no record folder)")
    return station.recorder.path


@router.get("")
def list_sessions(station: Store, _: Reader) -> list[dict]:
    from gcs.records.store import sessions

    current = station.recorder.session_id if station.recorder else None
    return [{**s, "current": s["id"] == current} for s in sessions(_db(station))]


@router.get("/{session_id}/report", response_class=HTMLResponse)
def session_report(session_id: int, station: Store, _: Reader) -> HTMLResponse:
    from gcs.records import report

    try:
        rows, events, cfg = report.rows_from_session(_db(station), session_id)
    except NoSessionError as exc:
        raise HTTPException(404, exc.public) from None
    if not rows:
        raise HTTPException(409, f"session {session_id} has no formation status yet")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report.html"
        report.write_report(rows, events, cfg or station.cfg,
                            f"session {session_id}: {(cfg or station.cfg).name}", out)
        return HTMLResponse(out.read_text())


@router.get("/{session_id}/export")
def session_export(session_id: int, station: Store, _: Reader,
                   format: str = "csv") -> FileResponse:
    from gcs.records.store import export_status

    if format not in ("csv", "parquet"):
        raise HTTPException(422, f"format {format!r}: expected csv or parquet")
    folder = Path(tempfile.mkdtemp(prefix="fgcs-export-"))
    out = folder / f"session_{session_id}.{format}"
    try:
        export_status(_db(station), session_id, out, format)
    except NoSessionError as exc:
        shutil.rmtree(folder, ignore_errors=True)
        raise HTTPException(404, exc.public) from None
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    # the temporary folder goes once the file has been sent
    return FileResponse(out, filename=out.name,
                        background=BackgroundTask(shutil.rmtree, folder, ignore_errors=True))
