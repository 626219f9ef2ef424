"""Sweeps (``fgcs sweep``) found in the station's sweep folder: their progress and report.

Read from the results folders alone (``sweep.json`` and the chunk files), so the station
imports nothing of the simulator; a report is the page ``fgcs sweep report DIR`` wrote.
"""

from __future__ import annotations

import json
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse

from gcs.server.auth import Reader

router = APIRouter(prefix="/api/sweeps", tags=["sweeps"])


def _folders(request: Request) -> dict[str, tuple[Path, dict]]:
    root = request.app.state.settings.sweep_dir
    if root is None:
        raise HTTPException(404, "the sweep folder is off (--sweep-dir none)")
    out = {}
    for manifest in sorted(Path(root).glob("*/sweep.json")):
        try:
            meta = json.loads(manifest.read_text())
            out[manifest.parent.name] = (manifest.parent, meta)
        except (OSError, ValueError):
            continue  # a folder being written, or not ours
    return out


@router.get("")
def list_sweeps(request: Request, _: Reader) -> list[dict]:
    rows = []
    for folder, (path, meta) in _folders(request).items():
        chunks = meta.get("chunks", [])
        done = [k for k in range(len(chunks)) if (path / "chunks" /
                                                  f"chunk-{k:05d}.parquet").exists()]
        rows.append({"folder": folder, "name": meta.get("name"),
                     "description": meta.get("spec", {}).get("description", ""),
                     "base": meta.get("base", {}).get("name"), "axes": meta.get("axes", []),
                     "runs": meta.get("runs"), "runs_done": sum(len(chunks[k]) for k in done),
                     "chunks": len(chunks), "chunks_done": len(done),
                     "created_unix_s": meta.get("created_unix_s"),
                     "report": (path / "report.html").exists()})
    return rows


@router.get("/{folder}/report")
def sweep_report(folder: str, request: Request, _: Reader) -> FileResponse:
    found = _folders(request).get(folder)  # by listing, never by joining the request's path
    if found is None:
        raise HTTPException(404, f"no sweep {folder!r} in the sweep folder")
    page = found[0] / "report.html"
    if not page.exists():
        raise HTTPException(404, f"sweep {folder!r} has no report yet: run `fgcs sweep "
                            f"report` on its folder")  # no server paths in answers
    return FileResponse(page, media_type="text/html")
