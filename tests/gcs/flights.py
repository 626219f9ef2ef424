"""One helper for the tests that fly a simulated swarm through a real station on loopback."""

import asyncio
import time

from gcs.core.station import Station
from sim.swarm import Swarm, build_drones
from tests import free_tcp_port
from wire.loop import settled_heap

MAX_LAG_WALL_S = 0.25  # a flight that falls further behind the wall clock slows down


async def fly(cfg, duration_s, speedup, seed=0, link="udpin:127.0.0.1:0", station_cls=Station,
              watch=None, **station_kw):
    """Fly ``cfg``'s drones for ``duration_s`` of drone time through a station (``station_cls``)
    listening on ``link`` (a free loopback port by default); returns (station, swarm), closed
    and stamped with ``ended_s``, the flight's end, for snapshots read later; the drones' clock
    ran at ``swarm.t_s / (station.ended_s - swarm.started_wall_s)`` (the speedup, or less on a
    machine that could not keep up). ``watch(swarm)`` is called between the swarm's ticks, at
    most every 50 ms of wall time: every drone is then at the same instant of its clock."""
    station = station_cls(cfg, [link], **station_kw)
    addr = await station.start()
    stop = asyncio.Event()
    task = asyncio.create_task(station.run(stop))
    swarm = Swarm(build_drones(cfg, seed), cfg.sim.dt_s)
    swarm.started_wall_s = time.monotonic()
    try:
        # one loop flies the drones and runs the station: on a loaded machine the flight
        # slows down (as SITL does) rather than runs many ticks while the station cannot read;
        # on a settled heap, as `fgcs station` and `fgcs sim swarm` run (a full collection
        # of the test suite's heap stalls the loop ~150 ms)
        with settled_heap():
            flight = asyncio.create_task(
                swarm.run(addr, duration_s, speedup, max_lag_wall_s=MAX_LAG_WALL_S))
            while watch is not None and not flight.done():
                watch(swarm)
                await asyncio.wait([flight], timeout=0.05)
            await flight
    finally:
        station.ended_s = time.monotonic()
        stop.set()
        await task
        station.close()
    return station, swarm



class StockFlight:
    """Stock drones on loopback: simulated ArduPlanes, one agent each (on UDP, as separate
    processes would be) and a station; the test drives it in flight time::

        async with StockFlight(cfg, speedup=5) as f:
            await f.until(2.0)
            await f.engage()            # GUIDED, then engage, through the station
            await f.until(60.0)
    """

    def __init__(self, cfg, speedup: float = 5.0, seed: int = 0, mapping=None,
                 duration_s: float = 1e6, autopilot_latency_wall_s: float = 0.0,
                 tcp: bool = False) -> None:
        self.cfg, self.speedup, self.seed, self.mapping = cfg, speedup, seed, mapping
        self.duration_s = duration_s
        self.latency_s = autopilot_latency_wall_s
        self.tcp = tcp  # each plane listens on TCP, as SITL does, and its agent connects
        self.samples: list[tuple] = []  # (t_s, {sysid: x_bar at t_s}, {sysid: (east, north)})

    async def __aenter__(self):
        from airborne.stock.agent import StockAgent
        from formation.config import parse_config

        cfg = self.cfg
        self.station = Station(cfg, ["udpin:127.0.0.1:0"])
        addr = await self.station.start()
        self.stop = asyncio.Event()
        self.tasks = [asyncio.create_task(self.station.run(self.stop))]
        stock = [d.id for d in cfg.drones if d.autopilot is not None]
        urls = {i: f"tcp:127.0.0.1:{free_tcp_port()}" if self.tcp else "udpin:127.0.0.1:0"
                for i in stock}
        self.agents = {i: StockAgent(cfg, i, urls[i], f"udpout:127.0.0.1:{addr[1]}",
                                     self.mapping) for i in stock}
        for a in self.agents.values():
            await a.open()
            self.tasks.append(asyncio.create_task(a.run(self.stop)))
        data = cfg.model_dump(mode="json")
        for d in data["drones"]:
            if d["id"] in self.agents:
                d["autopilot"]["url"] = urls[d["id"]] if self.tcp else (
                    f"udpin:127.0.0.1:{self.agents[d['id']].ap.bound[1]}")
        self.swarm = Swarm(build_drones(parse_config(data), self.seed), cfg.sim.dt_s,
                           autopilot_latency_wall_s=self.latency_s)
        self.planes = {d.sysid: d for d in self.swarm.drones}
        self.fly = asyncio.create_task(self.swarm.run(addr, self.duration_s, self.speedup,
                                                      self.stop, max_lag_wall_s=MAX_LAG_WALL_S))
        self.heap = settled_heap()  # as the processes it stands for run (wire.loop)
        self.heap.__enter__()
        return self

    async def __aexit__(self, *exc) -> None:
        self.stop.set()
        try:
            await self.fly
            for task in self.tasks:
                await task
            self.station.close()
        finally:
            self.heap.__exit__(None, None, None)

    @property
    def t_s(self) -> float:
        return self.swarm.t_s

    def sample(self) -> None:
        if all(a.fix for a in self.agents.values()):
            t = self.t_s
            g = {i: a.formation.guidance for i, a in self.agents.items()}
            xb = {i: float(g[i].x_bar[0] + g[i].x_bar_dot[0] * (t - a.fix["t_s"]))
                  for i, a in self.agents.items()}
            self.samples.append((t, xb, {i: (p.px, p.py) for i, p in self.planes.items()}))

    async def until(self, t_s: float, every_s: float = 0.5, each=None) -> None:
        """Fly to flight time ``t_s``, sampling every ``every_s`` (``each()`` too)."""
        next_s = self.t_s
        while self.t_s < t_s:
            assert not self.fly.done(), "the swarm stopped"
            await asyncio.sleep(0.01)
            if self.t_s >= next_s:
                next_s = self.t_s + every_s
                self.sample()
                if each is not None:
                    each()

    async def command(self, command: int, params: tuple, compid: int = 1, only=None):
        ids = list(self.agents) if only is None else only
        return await asyncio.gather(*(self.station.requests.command(i, command, params,
                                                                     compid=compid)
                                      for i in ids))

    async def set_mode(self, mode: int, only=None):
        from wire import formation_dialect as mavlink

        return await self.command(mavlink.MAV_CMD_DO_SET_MODE, (1, mode), only=only)

    async def engage(self, on: bool = True, only=None, guided: bool = True):
        """As an operator: GUIDED (optional), wait for the HEARTBEAT saying so, engage."""
        from wire import formation_dialect as mavlink
        from wire.messages import AGENT_COMPID

        if guided:
            results = await self.set_mode(mavlink.PLANE_MODE_GUIDED, only)
            assert all(r.state == "acked" for r in results), results
            await self.until(self.t_s + 1.2)
        return await self.command(mavlink.MAV_CMD_FORMATION_ENGAGE, (1.0 if on else 0.0,),
                                  compid=AGENT_COMPID, only=only)


def converged_at(samples, edges, below_m: float) -> float | None:
    """First sample time after which every edge gap stays below ``below_m`` to the end."""
    at = None
    for t, xb, _ in samples:
        if max(abs(xb[a] - xb[b]) for a, b in edges) < below_m:
            at = t if at is None else at
        else:
            at = None
    return at
