"""Server settings: one ``Settings`` per app, reached through the ``get_settings`` dependency
(tests build their own app with their own settings; never a module-level instance).

Tokens: ``token`` may write (and read); ``read_token``, if set, may only read. Without a
``token`` one is generated at start and printed (``token: <TOKEN>``). Environment variables
``FGCS_TOKEN`` and ``FGCS_READ_TOKEN`` set them without putting them on a command line.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from pydantic import BaseModel, Field

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = ROOT / "configs" / "default_8.yaml"
WEB_DIR = ROOT / "web"


class Settings(BaseModel):
    config_path: Path = DEFAULT_CONFIG
    links: list[str] | None = None  # None: the config's station.links
    forwards: list[str] | None = None
    host: str = "127.0.0.1"
    port: int = 8000
    token: str = Field(default_factory=lambda: os.environ.get("FGCS_TOKEN")
                       or secrets.token_urlsafe(24))
    read_token: str | None = Field(default_factory=lambda: os.environ.get("FGCS_READ_TOKEN"))
    record_dir: Path | None = Path("records")
    sweep_dir: Path | None = Path("sweeps")  # fgcs sweep's default results folder
    basemap: Path | None = None  # a raster PMTiles file under the map (else the config's)
    status_lines: bool = False  # fgcs serve / demo: fgcs station's status line a second
    relay_hz: float | None = None
    live_hz: float = 10.0  # WebSocket fleet state rate
    cors_origins: list[str] = []  # none by default
    web_dir: Path = WEB_DIR
    viser: bool = True  # the 3D scene at /viser/ (viser on 127.0.0.1, proxied)
    scene_hz: float = 10.0
    demo_swarm: bool = False  # start a simulated swarm of the config on loopback
    demo_speedup: float = 1.0
    replay: list[Path] | None = None  # open on a replay of these tlogs (fgcs replay --serve)
    replay_speed: float = 1.0
