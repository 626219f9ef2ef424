"""``fgcs station``: the station core without the web app, a status line a second.

Runs until SIGINT/SIGTERM (or ``duration_s`` of wall time), then closes every link, which
flushes the tlogs and persists the signing timestamps.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from formation.config import FormationConfig
from gcs.core.station import Station
from wire.loop import settled_heap, stop_on_signals


async def serve(cfg: FormationConfig, links: list[str], relay_hz: float = 5.0,
                duration_s: float | None = None, out=print, record_dir: Path | None = None,
                forwards: list[str] = (), db_path: Path | None = None) -> Station:
    st = cfg.station
    station = Station(cfg, links, relay_hz, sysid=st.sysid, lost_after_s=st.lost_after_s,
                      record_dir=record_dir, forwards=forwards, db_path=db_path)
    bound = await station.start()
    from airborne.stock.serve import hosted

    agents = hosted(cfg, bound) if bound[1] else []
    for link in station.links:
        signed = " (signed)" if link.signed else ""
        out(f"station listening on {link.describe()}{signed} for {cfg.name} "
            f"({len(cfg.ids)} drones, relay {relay_hz:g} Hz)")
    for link in station.forwards:
        out(f"forwarding to {link.describe()}")
    for link in station.links + station.forwards:
        if link.tlog is not None:
            out(f"recording {link.tlog.path}")
    if station.recorder is not None:
        r = station.recorder
        ended = f", ended {len(r.unclean)} unclean session(s) {r.unclean}" if r.unclean else ""
        out(f"session {r.session_id} in {r.path}{ended}")
    stop = asyncio.Event()
    with stop_on_signals(stop), settled_heap():
        task = asyncio.create_task(station.run(stop))
        agent_tasks = [asyncio.create_task(a.run(stop)) for a in agents]
        for a in agents:
            out(f"agent for drone {a.sysid}: autopilot {a.ap.describe()}, {a.mapping} mapping")
        start = time.monotonic()
        seen_events = 0
        try:
            while not stop.is_set():
                try:
                    await asyncio.wait_for(stop.wait(), 1.0)
                except TimeoutError:
                    pass
                fleet = station.fleet
                new = min(fleet.events_total - seen_events, len(fleet.events))
                for kind, _sysid, text in fleet.events[len(fleet.events) - new:]:
                    out(f"event {kind}: {text}")
                seen_events = fleet.events_total
                elapsed = time.monotonic() - start
                out(station.status_line(elapsed))
                for link in station.links:
                    if link.error and not link.up:
                        out(f"link {link.name} down: {link.error}")
                if duration_s is not None and elapsed >= duration_s:
                    stop.set()
        finally:
            stop.set()
            await task
            for t in agent_tasks:
                await t
            station.close()
    out("station stopped")
    return station
