"""A swarm of simulated drones on one asyncio loop, each its own MAVLink vehicle over UDP.

Every drone owns a UDP socket on 127.0.0.1 (its "radio") connected to the station (a stock
ArduPlane's, ``sim.arduplane``, to its agent instead), and one codec per component
(autopilot 1, agent 191), so each sequence stream is its own. One ticker steps all drones in
simulated time: tick k is due at wall ``start + k dt / speedup``; a late ticker catches up
tick by tick, so the simulation stays exact whatever the wall clock does.

Swarms in one process that fly one world (a drone restarted while the others fly on) share a
``Pace``: one wall-clock origin of simulated time, so when a late swarm slows down
(``max_lag_wall_s``) every swarm slows with it. Without it each swarm kept its own origin and,
on a loaded machine, they slipped apart by up to seconds of drone time: a restarted drone flew
at a different rate than its neighbours, as if its airspeed were off.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass, field

import numpy as np

from airborne.agent import FormationAgent
from formation.config import FormationConfig
from sim.arduplane import ArduPlane
from sim.dynamics import Unicycles, Wind
from sim.simulator import Simulation
from sim.vehicle import AUTOPILOT_COMPID, SimulatedDrone
from wire import formation_dialect as mavlink
from wire.codec import Codec
from wire.loop import settled_heap, stop_on_signals
from wire.messages import AGENT_COMPID
from wire.signing import SigningState


def _fly_group(cfg: FormationConfig, seed, only, station, duration_s, speedup,
               key=None) -> None:
    async def main() -> None:
        with stop_on_signals(asyncio.Event()) as stop, settled_heap():
            swarm = Swarm(build_drones(cfg, seed, only), cfg.sim.dt_s, signing_key=key)
            await swarm.run(station, duration_s, speedup, stop)
    asyncio.run(main())


def run_swarm(cfg: FormationConfig, station: tuple[str, int], duration_s: float,
              speedup: float = 1.0, only: set[int] | None = None, seed: int | None = None,
              processes: int = 1, signing_key: bytes | None = None) -> int:
    """Fly the config's drones (or ``only``) against ``station``, spread over ``processes``
    OS processes (drones dealt round robin); returns how many drones flew."""
    ids = [i for i in cfg.ids if only is None or i in only]
    if not ids:
        raise ValueError(f"drones: none of {sorted(only or [])} is in {cfg.name} ({cfg.ids})")
    processes = max(1, min(processes, len(ids)))
    groups = [set(ids[k::processes]) for k in range(processes)]
    if processes == 1:
        _fly_group(cfg, seed, groups[0], station, duration_s, speedup, signing_key)
        return len(ids)
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_fly_group,
                         args=(cfg, seed, g, station, duration_s, speedup, signing_key))
             for g in groups]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    failed = [p.exitcode for p in procs if p.exitcode]
    if failed:
        raise RuntimeError(f"{len(failed)} swarm process(es) failed: exit codes {failed}")
    return len(ids)


def build_drones(cfg: FormationConfig, seed: int | None = None,
                 only: set[int] | None = None) -> list[SimulatedDrone | ArduPlane]:
    """The config's drones (or those in ``only``) with the batch simulator's initial poses."""
    sim = Simulation(cfg, seed)  # seeded poses, offsets and gains exactly as the batch run
    ids = cfg.ids
    lay = sim.layout
    home = (cfg.home.lat_deg, cfg.home.lon_deg, cfg.home.alt_m)
    w = cfg.sim.wind
    rng = np.random.default_rng(sim.seed + 1)
    curves = None
    if sim.needs_curves:  # the meeting law: each drone's curve, flown alone as the batch's
        sim.calibrate()
        curves = sim.guidance.law.curves
    drones = []
    for k, d in enumerate(cfg.drones):
        if only is not None and d.id not in only:
            continue
        if d.autopilot is not None:
            drones.append(_stock(cfg, d, sim, k, home, rng))
            continue
        nbrs = tuple(sorted(ids[j] for j in lay.other[lay.owner == k]))
        mine = None if curves is None else (curves[0][:, k], curves[1][:, k])
        agent = FormationAgent(d.id, sim.gains, d.path.spec(), nbrs, dt_hint_s=sim.dt,
                               curves=mine)
        wind = Wind(1, w.east_mps, w.north_mps, w.gust_std_mps, w.gust_tau_s, rng)
        p = sim.plant
        plant = Unicycles(p.px[k:k + 1], p.py[k:k + 1], p.theta[k:k + 1], p.airspeed[k:k + 1],
                          wind, cfg.sim.omega_limit_radps, cfg.sim.integrator)
        drones.append(SimulatedDrone(d.id, agent, plant, home))
    return drones


def _stock(cfg: FormationConfig, d, sim: Simulation, k: int, home, rng) -> ArduPlane:
    """A drone with a stock autopilot: the simulated ArduPlane, sending where its agent
    listens (the udpin of ``autopilot.url``, as SITL's ``--out`` would), or listening on the
    TCP port of ``tcp:`` for its agent to connect (as SITL's 5760 + 10 i)."""
    import re

    if d.autopilot.kind != "arduplane":
        raise ValueError(f"drones[{k}].autopilot.kind: only the ArduPlane is simulated here")
    url = re.match(r"^(udpin|tcp):(127(?:\.\d{1,3}){3}|localhost):(\d+)(\?.*)?$",
                   d.autopilot.url or "")
    if url is None or not 0 < int(url.group(3)) < 65536:
        raise ValueError(f"drones[{k}].autopilot.url: the simulated ArduPlane sends to its "
                         "agent's udpin:127.x.x.x:PORT or listens on tcp:127.x.x.x:PORT "
                         f"(loopback, with a port), got {d.autopilot.url!r}")
    w, p = cfg.sim.wind, sim.plant
    wind = Wind(1, w.east_mps, w.north_mps, w.gust_std_mps, w.gust_tau_s, rng)
    ap = cfg.sim.arduplane
    where = (url.group(2), int(url.group(3)))
    # it holds the formation's v on its airspeed sensor, biased by the drone's offset
    cruise = cfg.gains.v_mps
    plane = ArduPlane(d.id, (p.px[k], p.py[k], p.theta[k]), cruise, home, wind, ap,
                      getattr(mavlink, f"PLANE_MODE_{ap.start_mode}"),
                      where if url.group(1) == "udpin" else None,
                      airspeed_bias_mps=float(p.airspeed[k]) - cruise)
    plane.listen = where if url.group(1) == "tcp" else None
    return plane


class _Radio(asyncio.DatagramProtocol):
    def __init__(self, swarm: Swarm, drone: SimulatedDrone) -> None:
        self.swarm, self.drone = swarm, drone
        self.rx = Codec(drone.sysid, AUTOPILOT_COMPID)
        self.tx = {AUTOPILOT_COMPID: Codec(drone.sysid, AUTOPILOT_COMPID),
                   AGENT_COMPID: Codec(drone.sysid, AGENT_COMPID)}
        if swarm.signing_key is not None:  # sign what we send, refuse what is not signed
            radio = SigningState(swarm.signing_key, time.time)  # stamps on the wall clock
            for c in (self.rx, *self.tx.values()):
                c.enable_signing(radio, time.time())
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        latency = self.swarm.latency_for(self.drone)
        if latency:
            asyncio.get_running_loop().call_later(latency, self._handle, data)
        else:
            self._handle(data)

    def _handle(self, data: bytes) -> None:
        for msg in self.rx.decode(data):
            # a TIMESYNC reads the clock as it is answered, as a real autopilot's does; the
            # last tick's time is up to a tick (20 ms of drone time) older, which hid a 10 ms
            # link each way from a stock agent at 1x (its round trips read no latency)
            t_s = self.swarm.clock_s() if msg.get_type() == "TIMESYNC" else self.swarm.t_s
            self.send(self.drone.handle(msg, t_s))

    def _out(self, frame: bytes) -> None:
        self.transport.sendto(frame)

    def error_received(self, exc) -> None:  # e.g. ICMP port unreachable: station not up yet
        self.swarm.errors += 1

    def send(self, items) -> None:
        if self.transport is None or self.transport.is_closing():
            return
        latency = self.swarm.latency_for(self.drone)
        for comp, msg in items:
            frame = self.tx[comp].encode(msg)
            if latency:
                asyncio.get_running_loop().call_later(latency, self._later, frame)
            else:
                self._out(frame)

    def _later(self, frame: bytes) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self._out(frame)


class _StreamRadio(_Radio):
    """A stock autopilot listening on TCP, as SITL does (port 5760 + 10 i): the agent connects;
    what it sends before anyone has connected is dropped."""

    def _out(self, frame: bytes) -> None:
        self.transport.write(frame)


class _Connection(asyncio.Protocol):
    def __init__(self, radio: _StreamRadio) -> None:
        self.radio = radio

    def connection_made(self, transport) -> None:
        self.transport = transport
        self.radio.transport = transport  # the newest connection is the one served

    def data_received(self, data: bytes) -> None:
        self.radio.datagram_received(data, None)

    def connection_lost(self, exc) -> None:
        if self.radio.transport is self.transport:
            self.radio.transport = None


@dataclass
class Pace:
    """One time base for the swarms of one simulated world [wall s of ``time.monotonic``].

    Simulated time t_s is due at wall ``origin_wall_s + t_s / speedup``; a swarm started later
    joins at the simulated time of its start (its drones' own clocks still boot at 0). Members
    keep in step: none runs a tick more than one tick ahead of the slowest, so a swarm that
    cannot keep up holds the others back instead of falling behind their world."""
    speedup: float
    origin_wall_s: float | None = None
    _next_s: dict[int, float] = field(default_factory=dict)  # member -> its next tick [sim s]

    def world_s(self, now_wall_s: float) -> float:
        if self.origin_wall_s is None:
            self.origin_wall_s = now_wall_s
        return (now_wall_s - self.origin_wall_s) * self.speedup

    def delay_wall_s(self, world_s: float, now_wall_s: float) -> float:
        """Wall seconds until ``world_s`` is due (negative: late)."""
        return self.origin_wall_s + world_s / self.speedup - now_wall_s

    def slow_down(self, late_wall_s: float) -> None:
        """Move simulated time later by ``late_wall_s`` for every swarm on this pace."""
        self.origin_wall_s += late_wall_s

    def join(self, member: int, now_wall_s: float) -> float:
        """Add ``member``; returns the world's simulated time now, which is the slowest
        member's next tick when one is late (not the wall clock's, or it would start ahead)."""
        world_s = min(self._next_s.values(), default=self.world_s(now_wall_s))
        self._next_s[member] = world_s
        return world_s

    def at(self, member: int, next_s: float | None) -> None:
        """``member``'s next tick is at ``next_s`` [sim s]; None: it has stopped."""
        if next_s is None:
            self._next_s.pop(member, None)
        else:
            self._next_s[member] = next_s

    def ahead(self, member: int, world_s: float, dt_s: float) -> bool:
        """Whether ticking at ``world_s`` would put ``member`` more than a tick ahead."""
        return any(t < world_s - dt_s for m, t in self._next_s.items() if m != member)


@dataclass
class Swarm:
    drones: list[SimulatedDrone | ArduPlane]
    dt_s: float
    t_s: float = 0.0  # the drones' clock: simulated seconds since this swarm started
    joined_s: float = 0.0  # when it started, in simulated seconds of its pace
    errors: int = 0
    radios: list[_Radio] = field(default_factory=list)
    signing_key: bytes | None = None  # MAVLink 2 signing of every drone's link
    autopilot_latency_wall_s: float = 0.0  # each way, stock autopilots only (see latency_for)
    pace: Pace | None = None  # the time base it flies on (set by run)

    def clock_s(self) -> float:
        """The drones' clock now [s], between ticks: the pace's time since this swarm joined,
        never before the last tick nor past the next (a late ticker's clock is its ticks')."""
        pace = self.pace
        if pace is None or pace.origin_wall_s is None:
            return self.t_s
        t_s = pace.world_s(time.monotonic()) - self.joined_s
        return min(max(t_s, self.t_s), self.t_s + self.dt_s)

    def latency_for(self, drone) -> float:
        """Wall seconds a stock autopilot's frames spend each way between it and its agent:
        SITL's TCP link and scheduler, which do not scale with the speedup (in drone time the
        latency grows with it, as it does under ``sim_vehicle.py --speedup``)."""
        return self.autopilot_latency_wall_s if isinstance(drone, ArduPlane) else 0.0

    async def run(self, station: tuple[str, int], duration_s: float, speedup: float = 1.0,
                  stop: asyncio.Event | None = None, max_lag_wall_s: float | None = None,
                  pace: Pace | None = None) -> None:
        """Fly for ``duration_s`` simulated seconds (or until ``stop``), ``speedup`` x real time.

        A late ticker runs the missed ticks back to back, so the drones' clocks keep to
        ``speedup`` x the wall clock (what keeps swarms in several processes in step). With
        ``max_lag_wall_s`` it never falls further behind than that: like SITL under
        ``--speedup`` on a loaded machine, simulated time slows down instead of running many
        ticks while whatever shares this loop (agents, station) cannot answer. Swarms of one
        world share ``pace`` (its speedup is theirs), so they slow down together."""
        if pace is None:
            pace = Pace(speedup)
        elif pace.speedup != speedup:
            raise ValueError(f"speedup {speedup} differs from the shared pace's {pace.speedup}")
        self.pace = pace
        loop = asyncio.get_running_loop()
        servers = []
        for d in self.drones:
            listen = getattr(d, "listen", None)
            if listen is not None:  # a TCP autopilot: the agent connects to it
                radio = _StreamRadio(self, d)
                servers.append(await loop.create_server(lambda r=radio: _Connection(r),
                                                        *listen))
            else:
                _, radio = await loop.create_datagram_endpoint(
                    lambda d=d: _Radio(self, d), local_addr=("127.0.0.1", 0),
                    remote_addr=getattr(d, "remote", None) or station)
            self.radios.append(radio)
        try:
            self.joined_s = joined_s = pace.join(id(self), time.monotonic())  # its boot
            k = 0
            steps = round(duration_s / self.dt_s)
            while k <= steps and not (stop is not None and stop.is_set()):
                while pace.ahead(id(self), joined_s + k * self.dt_s, self.dt_s):
                    await asyncio.sleep(self.dt_s / speedup / 4)  # a slower member catches up
                self.t_s = k * self.dt_s
                sent = 0
                for d, radio in zip(self.drones, self.radios, strict=True):
                    d.step(self.t_s, self.dt_s)
                    out = d.due(self.t_s)
                    radio.send(out)
                    sent += len(out)
                k += 1
                pace.at(id(self), joined_s + k * self.dt_s)
                delay = pace.delay_wall_s(joined_s + k * self.dt_s, time.monotonic())
                if max_lag_wall_s is not None and delay < -max_lag_wall_s:
                    pace.slow_down(-delay - max_lag_wall_s)  # slow down rather than burst
                    delay = -max_lag_wall_s
                if delay > 0:
                    await asyncio.sleep(delay)  # the loop reads every socket meanwhile
                else:  # late: asyncio reads one datagram per socket per turn of the loop, so
                    # a receiver sharing it (the station) gets a turn per datagram sent, or
                    # its socket backs up and everything it reads is old
                    for _ in range(max(sent, 1)):
                        await asyncio.sleep(0)
        finally:
            pace.at(id(self), None)
            for radio in self.radios:
                if radio.transport is not None:
                    radio.transport.close()
            for server in servers:
                server.close()
