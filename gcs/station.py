"""The station's MAVLink core, first cut: a UDP link, the vehicle registry and the relay.

Relay (the paper's ground relay): for every graph edge (i, j), j's latest FORMATION_STATUS is
sent to i alone as FORMATION_NEIGHBOR, at ``relay_hz`` of the drones' own clocks, stamped with
how long the station held it. Drone clocks may run faster than the wall clock (a swarm with
``--speedup``): each vehicle's clock rate is measured from its time_boot_ms against the wall,
and both the relay period and the hold stamps are converted with it.

Fault injection (``gcs.faults``) applies to everything the link sends. With ``record_dir``
every frame received and sent is written to a tlog (``gcs.tlog``).

Not yet here (issue 3 continues): tcp/serial/udpout links, several links, per-link signing,
forwarding, link statistics, the full ground-side monitor.
"""

from __future__ import annotations

import asyncio
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

from gcs.faults import Faults
from gcs.protocol import formation_dialect as mavlink
from gcs.protocol.codec import Codec
from gcs.protocol.messages import (
    STATION_COMPID,
    STATION_SYSID,
    FormationStatus,
    NeighbourState,
)
from gcs.tlog import TlogWriter, tlog_name
from sim.config import FormationConfig

Addr = tuple[str, int]


@dataclass
class Vehicle:
    """What the station knows of one sysid."""

    sysid: int
    addr: Addr
    heartbeat_wall_s: float | None = None
    status: FormationStatus | None = None
    status_wall_s: float = 0.0
    first_clock: tuple[int, float] | None = None  # (time_boot_ms, wall s) of the first status
    clock_rate: float = 1.0  # drone seconds per wall second
    other_addrs: set[Addr] = field(default_factory=set)  # same sysid seen elsewhere
    messages_in: int = 0
    last_wall_s: float = 0.0  # last message of any kind
    lost: bool = False
    rejoins: int = 0

    def held_ms(self, now_wall_s: float) -> int:
        return round((now_wall_s - self.status_wall_s) * self.clock_rate * 1000)


class _UdpIn(asyncio.DatagramProtocol):
    def __init__(self, station: Station) -> None:
        self.station = station
        self.rx: dict[Addr, Codec] = {}  # one parser per peer
        self.tx: dict[Addr, Codec] = {}
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: Addr) -> None:
        codec = self.rx.get(addr)
        if codec is None:
            codec = self.rx[addr] = Codec(self.station.sysid, STATION_COMPID)
        now = time.monotonic()
        tlog = self.station.tlog
        for msg in codec.decode(data):
            if tlog is not None:
                tlog.write(bytes(msg.get_msgbuf()), time.time())
            self.station.on_message(msg, addr, now)

    def send(self, msg, addr: Addr) -> None:
        codec = self.tx.get(addr)
        if codec is None:
            codec = self.tx[addr] = Codec(self.station.sysid, STATION_COMPID)
        data = codec.encode(msg)
        faults = self.station.faults
        if faults.active:
            faults.send(lambda d: self._transmit(d, addr), data,
                        self.station.fleet_clock_rate())
        else:
            self._transmit(data, addr)

    def _transmit(self, data: bytes, addr: Addr) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self.transport.sendto(data, addr)
            if self.station.tlog is not None:
                self.station.tlog.write(data, time.time())


class Station:
    """Registry + relay over one ``udpin`` link (loopback only unless told otherwise)."""

    def __init__(self, cfg: FormationConfig, relay_hz: float = 5.0,
                 sysid: int = STATION_SYSID, lost_after_s: float = 3.0,
                 faults: Faults | None = None, record_dir: Path | None = None) -> None:
        if not relay_hz > 0:
            raise ValueError(f"relay rate must be > 0 Hz, got {relay_hz}")
        self.cfg, self.relay_hz, self.sysid = cfg, relay_hz, sysid
        self.lost_after_s = lost_after_s  # of drone time
        self.faults = faults or Faults()  # on everything this link sends
        self.record_dir = record_dir
        self.tlog: TlogWriter | None = None
        ids = cfg.ids
        self.edges = [(ids[a], ids[b]) for a, b in cfg.edge_indices()]
        self.vehicles: dict[int, Vehicle] = {}
        self.relayed = 0
        self.gap_history: list[tuple[float, float]] = []  # (drone time s, max edge gap m)
        self._link: _UdpIn | None = None
        self._handlers = {
            "HEARTBEAT": self._on_heartbeat,
            "FORMATION_STATUS": self._on_status,
        }

    # -- incoming ----------------------------------------------------------------------------
    def on_message(self, msg, addr: Addr, now_s: float) -> None:
        sysid = msg.get_srcSystem()
        v = self.vehicles.get(sysid)
        if v is None:
            v = self.vehicles[sysid] = Vehicle(sysid, addr)
        elif addr != v.addr:
            if v.lost:  # the drone came back on a new socket (restart): follow it
                v.addr, v.first_clock, v.status = addr, None, None
            else:
                v.other_addrs.add(addr)
        if v.lost:
            v.lost = False
            v.rejoins += 1
        v.last_wall_s = now_s
        v.messages_in += 1
        fn = self._handlers.get(msg.get_type())
        if fn is not None:
            fn(v, msg, now_s)

    def _on_heartbeat(self, v: Vehicle, msg, now_s: float) -> None:
        v.heartbeat_wall_s = now_s

    def _on_status(self, v: Vehicle, msg, now_s: float) -> None:
        v.status = FormationStatus.from_message(msg)
        v.status_wall_s = now_s
        if v.first_clock is None:
            v.first_clock = (v.status.time_boot_ms, now_s)
        else:
            tb0, w0 = v.first_clock
            if now_s - w0 > 0.5:
                v.clock_rate = (v.status.time_boot_ms - tb0) / 1000.0 / (now_s - w0)

    # -- relay -------------------------------------------------------------------------------
    def fleet_clock_rate(self) -> float:
        rates = [v.clock_rate for v in self.vehicles.values() if v.status is not None]
        return statistics.median(rates) if rates else 1.0

    def check_lost(self, now_s: float) -> list[int]:
        """Mark vehicles silent for ``lost_after_s`` of drone time as lost; returns new ones."""
        limit = self.lost_after_s / self.fleet_clock_rate()
        newly = []
        for v in self.vehicles.values():
            if not v.lost and now_s - v.last_wall_s > limit:
                v.lost = True
                newly.append(v.sysid)
        return newly

    def relay_once(self, now_s: float) -> int:
        """Send every edge's neighbour state, each to its one user; returns messages sent.
        A lost drone's last state is not relayed: its neighbours see it go stale."""
        self.check_lost(now_s)
        sent = 0
        for a, b in self.edges:
            for i, j in ((a, b), (b, a)):
                vi, vj = self.vehicles.get(i), self.vehicles.get(j)
                if (vi is None or vj is None or vj.status is None or self._link is None
                        or vi.lost or vj.lost):
                    continue
                ns = NeighbourState.relaying(vj.status, i, j, vj.held_ms(now_s))
                self._link.send(ns.to_message(), vi.addr)
                sent += 1
        self.relayed += sent
        self._record_gap(now_s)
        return sent

    def _record_gap(self, now_s: float) -> None:
        """Largest edge gap now, each x_bar extrapolated from when the station received it.

        Drone clocks are never compared with each other (two swarm processes, or two real
        autopilots, boot at different times): a value's age is the station's own time since
        it arrived, in that drone's clock rate. The time recorded is the median of the drones'
        clocks extrapolated to now."""
        vs = {i: v for i, v in self.vehicles.items() if v.status is not None and not v.lost}
        if not self.edges or any(i not in vs or j not in vs for i, j in self.edges):
            return
        x, t = {}, []
        for i, v in vs.items():
            age_s = (now_s - v.status_wall_s) * v.clock_rate
            x[i] = v.status.x_bar_m + v.status.x_bar_dot_mps * age_s
            t.append(v.status.time_boot_ms / 1000.0 + age_s)
        self.gap_history.append((statistics.median(t),
                                 max(abs(x[i] - x[j]) for i, j in self.edges)))

    def max_gap_m(self) -> float | None:
        return self.gap_history[-1][1] if self.gap_history else None

    def status_line(self, elapsed_s: float) -> str:
        """One line a second for ``fgcs station``."""
        seen = sum(1 for i in self.cfg.ids if i in self.vehicles and not self.vehicles[i].lost)
        lost = sorted(v.sysid for v in self.vehicles.values() if v.lost)
        gap = self.max_gap_m()
        state = (f"lost {lost}" if lost else
                 "waiting for drones" if seen < len(self.cfg.ids) or gap is None
                 else "converged" if gap < 1.0 else "converging")
        gap_txt = "-" if gap is None else f"{gap:.2f} m"
        return (f"t {elapsed_s:6.1f} s  drones {seen}/{len(self.cfg.ids)}  max gap {gap_txt}  "
                f"relayed {self.relayed}  clock x{self.fleet_clock_rate():.2f}  {state}")


    # -- running -----------------------------------------------------------------------------
    async def start(self, host: str = "127.0.0.1", port: int = 14550) -> Addr:
        """Listen (udpin); returns the bound address (port 0 picks a free one)."""
        loop = asyncio.get_running_loop()
        transport, self._link = await loop.create_datagram_endpoint(
            lambda: _UdpIn(self), local_addr=(host, port))
        bound = transport.get_extra_info("sockname")[:2]
        if self.record_dir is not None:
            name = tlog_name(time.time(), f"udpin:{bound[0]}:{bound[1]}")
            self.tlog = TlogWriter(Path(self.record_dir) / name)
        return bound

    async def run(self, stop: asyncio.Event) -> None:
        """Relay at ``relay_hz`` of the drones' clocks, heartbeat at 1 Hz wall, until ``stop``."""
        next_hb = 0.0
        while not stop.is_set():
            now = time.monotonic()
            self.relay_once(now)
            if now >= next_hb and self._link is not None:
                hb = mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                    mavlink.MAV_STATE_ACTIVE, 3)
                for v in self.vehicles.values():
                    self._link.send(hb, v.addr)
                next_hb = now + 1.0
            try:
                await asyncio.wait_for(stop.wait(), 1.0 / self.relay_hz / self.fleet_clock_rate())
            except TimeoutError:
                pass

    def close(self) -> None:
        if self._link is not None and self._link.transport is not None:
            self._link.transport.close()
        if self.tlog is not None:
            self.tlog.close()


async def serve(cfg: FormationConfig, host: str, port: int, relay_hz: float = 5.0,
                duration_s: float | None = None, out=print,
                record_dir: Path | None = None) -> Station:
    """Run a station until SIGINT/SIGTERM (or ``duration_s`` of wall time)."""
    import signal

    station = Station(cfg, relay_hz, record_dir=record_dir)
    bound = await station.start(host, port)
    out(f"station listening on udpin:{bound[0]}:{bound[1]} for {cfg.name} "
        f"({len(cfg.ids)} drones, relay {relay_hz:g} Hz)")
    if station.tlog is not None:
        out(f"recording {station.tlog.path}")
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    task = asyncio.create_task(station.run(stop))
    start = time.monotonic()
    try:
        while not stop.is_set():
            try:
                await asyncio.wait_for(stop.wait(), 1.0)
            except TimeoutError:
                pass
            elapsed = time.monotonic() - start
            out(station.status_line(elapsed))
            if duration_s is not None and elapsed >= duration_s:
                stop.set()
    finally:
        stop.set()
        await task
        station.close()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    out("station stopped")
    return station
