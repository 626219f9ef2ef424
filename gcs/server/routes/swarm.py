"""Simulated swarms started from the dashboard: the running config (or an uploaded one) flown
by ``fgcs sim swarm`` as a child process against the station's first UDP listening link.

One swarm at a time; it stops when asked, when the server stops, or when its duration ends.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import yaml
from fastapi import APIRouter, HTTPException, Request
from pydantic import BaseModel, Field

from gcs.server.auth import Reader, Writer
from gcs.server.deps import Live, Who

router = APIRouter(prefix="/api/swarm", tags=["swarm"])


class SwarmBody(BaseModel):
    speedup: float = Field(1.0, gt=0, le=50)
    duration_s: float = Field(3600.0, gt=0)
    seed: int | None = None


def _state(request: Request) -> dict:
    proc = getattr(request.app.state, "swarm_proc", None)
    running = proc is not None and proc.poll() is None
    return {"running": running, "pid": proc.pid if running else None,
            "exit_code": None if proc is None or running else proc.returncode,
            "config": getattr(request.app.state, "swarm_config", None)}


@router.get("")
def status(request: Request, _: Reader) -> dict:
    return _state(request)


@router.post("", status_code=201)
def start(body: SwarmBody, request: Request, station: Live, _: Writer, who: Who) -> dict:
    if _state(request)["running"]:
        raise HTTPException(409, "a simulated swarm is already running: stop it first")
    udp = [link for link in station.links if link.url.scheme == "udpin" and link.up]
    if not udp:
        raise HTTPException(409, "the station has no udpin link for simulated drones")
    host, port = udp[0].bound
    tmp = Path(tempfile.mkdtemp(prefix="fgcs-swarm-"))
    path = tmp / f"{station.cfg.name}.yaml"
    path.write_text(yaml.safe_dump(station.cfg.model_dump(mode="json")))
    cmd = [sys.executable, "-m", "gcs.cli", "sim", "swarm", str(path), "--gcs",
           f"udp:{host}:{port}", "--speedup", f"{body.speedup:g}", "--duration",
           f"{body.duration_s:g}"] + ([] if body.seed is None else ["--seed", str(body.seed)])
    request.app.state.swarm_proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                                    stderr=subprocess.DEVNULL)
    request.app.state.swarm_config = station.cfg.name
    station.fleet.event("swarm", 0, f"{who}: started a simulated swarm of {station.cfg.name}"
                         f" ({len(station.cfg.ids)} drones, x{body.speedup:g})")
    return _state(request)


@router.delete("")
def stop(request: Request, station: Live, _: Writer, who: Who) -> dict:
    proc = getattr(request.app.state, "swarm_proc", None)
    if proc is None or proc.poll() is not None:
        raise HTTPException(409, "no simulated swarm is running")
    stop_process(proc)
    station.fleet.event("swarm", 0, f"{who}: stopped the simulated swarm")
    return _state(request)


def stop_process(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
