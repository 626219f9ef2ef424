"""One helper for the tests that fly a simulated swarm through a real station on loopback."""

import asyncio
import time

from gcs.station import Station
from sim.swarm import Swarm, build_drones


async def fly(cfg, duration_s, speedup, seed=0, link="udpin:127.0.0.1:0", **station_kw):
    """Fly ``cfg``'s drones for ``duration_s`` of drone time through a station listening on
    ``link`` (a free loopback port by default); returns (station, swarm), the station closed
    and stamped with ``ended_s``, the flight's end, for snapshots read later."""
    station = Station(cfg, [link], **station_kw)
    addr = await station.start()
    stop = asyncio.Event()
    task = asyncio.create_task(station.run(stop))
    swarm = Swarm(build_drones(cfg, seed), cfg.sim.dt_s)
    try:
        await swarm.run(addr, duration_s, speedup)
    finally:
        station.ended_s = time.monotonic()
        stop.set()
        await task
        station.close()
    return station, swarm
