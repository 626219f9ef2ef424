"""Replay in the web app: a recorded flight shown by the dashboard, the plots and the viser
scene exactly as a live one, with pause, seek and speed (1x-50x).

A ``Player`` owns its own ``Station`` (no link, no recorder, nothing sent:
``gcs.records.replay``) fed from the tlogs on a virtual clock. While a replay is shown every
view reads the player's station (``deps.view``); routes that would act on the fleet answer 409,
and the live station keeps running and recording underneath. Seeking forward feeds frames as
fast as possible; seeking back rebuilds the station from the first frame (the pipeline has no
undo), in slices that yield to the event loop so the server stays responsive. ``epoch`` changes
on every seek, telling the dashboard to clear its plots.
"""

from __future__ import annotations

import asyncio
import contextlib
from pathlib import Path

from formation.config import FormationConfig
from gcs.records.replay import Replay, replay_station, tlog_span_s

SPEEDS = (1.0, 50.0)  # allowed range, x real time
SLICE_FRAMES = 2000  # frames fed between yields to the event loop
TICK_S = 0.05  # the player's wall-clock period


class Player:
    def __init__(self, cfg: FormationConfig, paths: list[Path], source: str) -> None:
        self.cfg, self.paths, self.source = cfg, [Path(p) for p in paths], source
        for p in self.paths:
            if not p.is_file():
                raise FileNotFoundError(f"tlog {p} does not exist")
        first, last = tlog_span_s(self.paths)
        self.duration_s = last - first
        self.speed, self.paused, self.epoch = 1.0, False, 0
        self.finished = False
        self.behind = False  # could not keep up with the speed asked for
        self._build()

    def _build(self) -> None:
        self.station = replay_station(self.cfg)
        self.replay = Replay(self.station, self.paths)
        self.finished = False

    @property
    def now_s(self) -> float:
        return self.replay.now_s

    def set_speed(self, speed: float) -> None:
        lo, hi = SPEEDS
        if not lo <= speed <= hi:
            raise ValueError(f"speed {speed:g}: must be within {lo:g}..{hi:g} x real time")
        self.speed = speed

    async def seek(self, t_s: float) -> None:
        """Show the flight at replay time ``t_s`` [s] (clamped to the recording)."""
        t_s = min(max(t_s, 0.0), self.duration_s)
        if t_s < self.replay.now_s:
            self._build()
        self.epoch += 1
        while self.replay.advance(t_s, SLICE_FRAMES) and self.replay.now_s < t_s:
            await asyncio.sleep(0)
        self.finished = self.replay.next_s() is None

    def state(self) -> dict:
        end = self.replay.end
        return {"source": self.source, "tlogs": [p.name for p in self.paths],
                "t_s": self.replay.now_s, "duration_s": self.duration_s,
                "t0_unix_s": self.replay.t0_unix_s, "speed": self.speed, "paused": self.paused,
                "finished": self.finished, "behind": self.behind, "epoch": self.epoch,
                "frames": self.replay.frames, "valid_frames": self.replay.valid_frames,
                "damage": self.replay.damage(),
                "stopped_at": end.stopped_at, "stop_reason": end.reason or None}

    async def run(self, stop: asyncio.Event) -> None:
        """Advance ``speed`` x wall time every tick while playing."""
        loop = asyncio.get_running_loop()
        last = loop.time()
        while not stop.is_set():
            now = loop.time()
            dt, last = now - last, now
            if not self.paused and not self.finished:
                target = self.replay.now_s + dt * self.speed
                more = self.replay.advance(target, SLICE_FRAMES * 5)
                self.behind = more and self.replay.now_s < target - 0.5
                self.finished = not more
                if self.behind:
                    last = loop.time()  # drop the lag rather than burst to catch up
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), TICK_S)
