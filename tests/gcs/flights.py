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


async def fly_stock(cfg, duration_s, speedup, seed=0, mapping=None, engage_at_s=2.0,
                    sample_every_s=0.5, on_sample=None):
    """Fly ``cfg``'s stock drones: simulated ArduPlanes, one agent each (on loopback UDP,
    as separate processes would be), a station. At ``engage_at_s`` of flight the station
    sets GUIDED and engages every drone, as an operator would. Returns (station, agents,
    samples, engaged_s): samples are (t_s, {sysid: x_bar extrapolated to t_s}, {sysid:
    (east, north)}), taken every ``sample_every_s`` of flight."""
    from gcs.protocol import formation_dialect as mavlink
    from gcs.protocol.messages import AGENT_COMPID
    from gcs.stock.agent import StockAgent

    station = Station(cfg, ["udpin:127.0.0.1:0"])
    addr = await station.start()
    stop = asyncio.Event()
    tasks = [asyncio.create_task(station.run(stop))]
    agents = {d.id: StockAgent(cfg, d.id, "udpin:127.0.0.1:0", f"udpout:127.0.0.1:{addr[1]}",
                               mapping) for d in cfg.drones if d.autopilot is not None}
    for a in agents.values():
        await a.open()
        tasks.append(asyncio.create_task(a.run(stop)))
    data = cfg.model_dump(mode="json")
    for d in data["drones"]:
        if d["id"] in agents:
            d["autopilot"]["url"] = f"udpin:127.0.0.1:{agents[d['id']].ap.bound[1]}"
    from sim.config import parse_config

    swarm = Swarm(build_drones(parse_config(data), seed), cfg.sim.dt_s)
    fly_task = asyncio.create_task(swarm.run(addr, duration_s, speedup))
    samples, engaged_s, next_s = [], None, 0.0
    try:
        while not fly_task.done():
            await asyncio.sleep(0.02)
            t = swarm.t_s
            if engaged_s is None and t >= engage_at_s:
                results = await asyncio.gather(*(
                    station.requests.command(i, mavlink.MAV_CMD_DO_SET_MODE,
                                             (1, mavlink.PLANE_MODE_GUIDED)) for i in agents))
                assert all(r.state == "acked" for r in results), results
                await asyncio.sleep(1.2 / speedup)  # the next HEARTBEAT says GUIDED
                results = await asyncio.gather(*(
                    station.requests.command(i, mavlink.MAV_CMD_FORMATION_ENGAGE, (1,),
                                             compid=AGENT_COMPID) for i in agents))
                assert all(r.state == "acked" for r in results), results
                engaged_s = swarm.t_s
            if t >= next_s and all(a.fix for a in agents.values()):
                next_s = t + sample_every_s
                xb = {i: float(a.formation.guidance.x_bar[0] + a.formation.guidance.x_bar_dot[0]
                               * (t - a.fix["t_s"])) for i, a in agents.items()}
                pos = {i: (d.px, d.py) for i, d in ((d.sysid, d) for d in swarm.drones)}
                samples.append((t, xb, pos))
                if on_sample is not None:
                    on_sample(samples[-1], agents)
        await fly_task
    finally:
        stop.set()
        fly_task.cancel()
        for task in tasks:
            await task
        station.close()
    return station, agents, samples, engaged_s
