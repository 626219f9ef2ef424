"""Telemetry logs in the standard tlog format: per frame, big-endian uint64 Unix time [us] then
the raw MAVLink frame, exactly as QGroundControl and MAVProxy write them, so pymavlink's
``mavutil`` and ``mavlogdump.py`` read them back. (``mavutil``'s own ``setup_logfile`` writes
nothing on UDP links; the station writes its tlogs itself.)

Writes are buffered and flushed at least every ``flush_every_s`` of wall time and on close, so
a crash loses at most that much.
"""

from __future__ import annotations

import struct
from datetime import UTC, datetime
from pathlib import Path

_STAMP = struct.Struct(">Q")


def tlog_name(start_unix_s: float, link: str) -> str:
    """``20261214T213000Z_udpin_127.0.0.1_14550.tlog`` for a link's run."""
    stamp = datetime.fromtimestamp(start_unix_s, UTC).strftime("%Y%m%dT%H%M%SZ")
    safe = "".join(c if c.isalnum() or c in ".-" else "_" for c in link)
    return f"{stamp}_{safe}.tlog"


class TlogWriter:
    """Append frames to one tlog file."""

    def __init__(self, path: str | Path, flush_every_s: float = 1.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = self.path.open("xb")  # one file per link per run: never overwrite
        self.flush_every_s = flush_every_s
        self._last_flush_s = 0.0
        self.frames = 0

    def write(self, frame: bytes, unix_s: float) -> None:
        self._f.write(_STAMP.pack(int(unix_s * 1e6)) + frame)
        self.frames += 1
        if unix_s - self._last_flush_s >= self.flush_every_s:
            self._f.flush()
            self._last_flush_s = unix_s

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()
