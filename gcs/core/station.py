"""The station's MAVLink core: links, the vehicle registry, the relay and the ground monitor.

Several links at once (``wire.links``: udpin, udpout, tcp, serial), each with its own codecs,
faults, budget, signing and tlog; every vehicle in one registry (``gcs.core.fleet``) whatever
link it is heard on; the relay (``gcs.core.relay``) at ``relay_hz`` of the drones' own clocks;
the monitor (``gcs.core.monitor``) from standard telemetry alone; extra ``forwards`` outputs
receive a copy of every frame from the vehicles, byte for byte (signatures intact), so
QGroundControl or MAVProxy can watch the same drones. Forward outputs are watch-only (what they
send is counted, not passed on) unless their URL says ``control=1``: then the commands,
parameter requests and sets and mode changes they address to a vehicle are passed on.

Drone clocks may run faster than the wall clock (a swarm with ``--speedup``): each vehicle's
clock rate is measured from its time_boot_ms, and the relay period, lost timeout and hold
stamps follow it. The station sends its HEARTBEAT at 1 Hz and a TIMESYNC request to each
vehicle at 1 Hz; the round trips give the transit estimates (``transit_ms``) an agent falls
back on when a relayed value carries no stamp in its clock (``gcs.core.relay``). Making,
adding and removing links, forward outputs and the signing state: ``gcs.core.linkset``.
"""

from __future__ import annotations

import asyncio
import logging
import statistics
import time
from collections import deque
from pathlib import Path

from formation.config import FormationConfig
from gcs.core.alerts import AlertBoard, alerts
from gcs.core.fleet import Fleet, Vehicle
from gcs.core.handlers import Handlers
from gcs.core.history import History
from gcs.core.linkset import LinkSet
from gcs.core.monitor import GroundMonitor
from gcs.core.relay import Relay
from gcs.core.requests import Requests
from gcs.core.statustext import TextInbox
from wire import formation_dialect as mavlink
from wire.links import REMOTE, Link, UdpLink
from wire.messages import STATION_SYSID, Flags
from wire.signing import refused_causes
from wire.urls import LinkUrl, parse_link

GAP_MEDIAN_OF = 3  # relay rounds whose edge gaps make one measurement (see _record_gap)


class Station(Handlers, LinkSet):
    """Registry + relay + monitor over any number of links."""

    def __init__(self, cfg: FormationConfig, links: list[LinkUrl | str] | None = None,
                 relay_hz: float = 5.0, sysid: int = STATION_SYSID, lost_after_s: float = 3.0,
                 record_dir: Path | None = None, forwards: list[LinkUrl | str] = (),
                 state_dir: Path | None = None, db_path: Path | None = None) -> None:
        if not relay_hz > 0:
            raise ValueError(f"relay rate must be > 0 Hz, got {relay_hz}")
        if not 1 <= sysid <= 255:
            raise ValueError(f"station sysid {sysid} is not in 1..255")
        self.cfg, self.relay_hz, self.sysid = cfg, relay_hz, sysid
        self.record_dir = record_dir
        self.state_dir = Path(state_dir) if state_dir else (
            Path(record_dir) if record_dir else None)
        ids = cfg.ids
        self.edges = [(ids[a], ids[b]) for a, b in cfg.edge_indices()]
        self.fleet = Fleet(ids, lost_after_s)
        self.relay = Relay(self.fleet, self.edges)
        self.monitor = GroundMonitor(cfg)
        self.gap_history: list[tuple[float, float]] = []  # (drone time s, max edge gap m)
        self.edge_gaps: deque = deque(maxlen=200)  # (drone time s, {edge: gap m}), in formation
        self._raw_gaps: deque = deque(maxlen=GAP_MEDIAN_OF)  # {edge: gap m}, unfiltered
        urls = [parse_link(u) if isinstance(u, str) else u
                for u in (["udpin:127.0.0.1:14550"] if links is None else links)]
        fwd = [parse_link(u) if isinstance(u, str) else u for u in forwards]
        names = [str(u) for u in urls + fwd if u.port != 0 or u.scheme == "serial"]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"link {sorted(dup)[0]} is given twice")
        self._signing_stamps = self._load_signing()
        self.links: list[Link] = [self._new_link(u) for u in urls]
        self.forwards: list[Link] = [self._new_link(u, forward=True) for u in fwd]
        self.forward_ignored = 0  # what forward outputs sent and was not passed on
        self.forward_passed = 0
        self._timesync: dict[int, tuple[int, float]] = {}  # ts1 ns -> (sysid, sent wall s)
        self._handlers = {
            "HEARTBEAT": self._on_heartbeat,
            "FORMATION_STATUS": self._on_status,
            "GLOBAL_POSITION_INT": self._on_position,
            "VFR_HUD": self._on_vfr_hud,
            "ATTITUDE": self._on_attitude,
            "SYS_STATUS": self._on_sys_status,
            "GPS_RAW_INT": self._on_gps_raw_int,
            "BATTERY_STATUS": self._on_battery_status,
            "TIMESYNC": self._on_timesync,
            "PARAM_VALUE": self._on_param_value,
            "FORMATION_ASSIGNMENT_ACK": self._on_assignment_ack,
            "COMMAND_ACK": self._on_command_ack,
            "STATUSTEXT": self._on_statustext,
        }
        self.requests = Requests(self)
        self.db_path = db_path
        self.recorder = None  # opened in start(): gcs.records.store
        self.texts = TextInbox()  # STATUSTEXT reassembly and rate limit (gcs.core.statustext)
        self.alert_board = AlertBoard()  # what the views show (hysteresis: gcs.core.alerts)
        self.history = History()  # what the plots open with, in flight seconds

    def reconfigure(self, cfg: FormationConfig) -> None:
        """Switch to a new (already applied) config: relay edges, config ids, ground monitor.
        Monitor tracks of drones whose path is unchanged carry over."""
        old_paths = {d.id: d.path for d in self.cfg.drones}
        ids = cfg.ids
        self.cfg = cfg
        self.edges = [(ids[a], ids[b]) for a, b in cfg.edge_indices()]
        self.relay = Relay(self.fleet, self.edges, self.relay.sent, self.relay.skipped)
        self.fleet.config_ids = list(ids)
        for v in self.fleet.vehicles.values():
            v.in_config = v.sysid in ids
        monitor = GroundMonitor(cfg)
        for d in cfg.drones:
            if old_paths.get(d.id) == d.path and d.id in self.monitor.tracks:
                monitor.tracks[d.id] = self.monitor.tracks[d.id]
        self.monitor = monitor

    # -- compatibility helpers --------------------------------------------------------------
    @property
    def vehicles(self) -> dict[int, Vehicle]:
        return self.fleet.vehicles

    @property
    def relayed(self) -> int:
        return self.relay.sent

    def fleet_clock_rate(self) -> float:
        return self.fleet.clock_rate()

    # -- incoming ----------------------------------------------------------------------------
    def _on_frame(self, msg, link: Link, key, now_s: float) -> None:
        if msg.get_srcSystem() == self.sysid:
            return  # our own sysid echoed back (a loop in the network): never a vehicle
        v = self.fleet.on_frame(msg, link, key, now_s)
        if v is None:
            return  # a redundant copy
        if self.forwards:
            frame = bytes(msg.get_msgbuf())
            for f in self.forwards:
                f.send_raw(frame)
        fn = self._handlers.get(msg.get_type())
        if fn is not None:
            try:
                fn(v, msg, now_s)
            except ValueError as exc:  # a well-formed frame with a bad value: say which
                self.fleet.event("bad_value", v.sysid, f"{msg.get_type()} from {v.sysid}: {exc}")

    # -- periodic ----------------------------------------------------------------------------
    def relay_once(self, now_s: float) -> int:
        """One relay round (redundancy and conflicts are judged once a second, in ``run``)."""
        self.fleet.check_lost(now_s)
        self.watch_alerts(now_s)
        self.history.update(self, now_s)
        self.monitor.flush()
        if self.recorder is not None:
            unix_s = time.time()
            for v in self.vehicles.values():  # the loss is summed only for a row kept
                if v.lost or v.status is None or not self.recorder.status_due(v.sysid, unix_s):
                    continue
                route = v.primary(now_s)
                if route is not None:
                    self.recorder.record_status(v, unix_s, route.link.stats.loss_pct(v.sysid))
        sent = self.relay.once(now_s)
        self._record_gap(now_s)
        return sent

    def _each_second(self, now_s: float) -> None:
        self.fleet.evaluate(now_s)
        for sysid, n in self.texts.dropped().items():
            self.fleet.event("statustext_dropped", sysid, f"sysid {sysid}: {n} STATUSTEXT "
                             "dropped in the last second (over the per-source rate limit)")
        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                               0, 0, mavlink.MAV_STATE_ACTIVE, 3)
        for link in self.links + self.forwards:
            link.stats.tick(now_s)
            if isinstance(link, UdpLink) and link.url.scheme == "udpin":
                link.expire_peers(now_s)
                for key, p in list(link.peers.items()):
                    if p.valid and now_s - p.last_heard_s < 10.0:
                        link.send(hb, key)
            else:
                link.send(hb, REMOTE)

    def _ask_timesync(self, now_s: float) -> None:
        """A TIMESYNC request to every drone, each stamped as it leaves: half the least
        round trip is that drone's one-way transit (``Vehicle.one_way_s``). Called last in a turn
        of the station's loop, just before it waits: what the station still had to do after
        sending (the second's bookkeeping, a relay round) used to count in every round trip,
        because a drone whose agent shares this loop (a stock agent hosted here, the tests'
        swarm) reads only once the station waits; that made 2.6-9 ms of round trip on
        loopback under load, ~1-4 ms of made-up transit each way, and every relayed value
        looked that much younger: 0.06-0.28 m of steady gap on arduplane_3 at 4x."""
        self._timesync = {k: s for k, s in self._timesync.items() if now_s - s[1] < 5.0}
        for v in self.fleet.vehicles.values():
            route = v.primary(now_s)
            if v.lost or route is None:
                continue
            ts1 = time.monotonic_ns()
            while ts1 in self._timesync:
                ts1 += 1
            route.link.send(mavlink.MAVLink_timesync_message(0, ts1), route.key)
            self._timesync[ts1] = (v.sysid, time.monotonic())  # as it left

    def watch_alerts(self, now_s: float) -> None:
        """Update the alert board (each relay round, right after the lost check, at station
        time ``now_s``) and record each alert as an event when it is raised and when it
        clears, so sessions and reports keep what the dashboard showed, to a relay period."""
        raised, cleared = self.alert_board.update(alerts(self), now_s)
        for a in raised:  # logged as a warning when its severity is error
            self.fleet.event("alert", a["sysid"], f"raised: {a['text']}",
                             logging.WARNING if a["severity"] == "error" else None)
        for a in cleared:
            self.fleet.event("alert", a["sysid"], f"cleared: {a['text']}")

    def _record_gap(self, now_s: float) -> None:
        """Largest edge gap from the drones' own x_bar reports, each extrapolated to now: over
        its age in that drone's clock as drones are compared (``Vehicle.compare_clock``: the
        stamps' bound, which misses the uplink) plus its uplink transit; each edge's gap the
        median of its last ``GAP_MEDIAN_OF`` rounds.

        The median is a measurement filter, not smoothing of the formation: an x_bar gap moves
        at the difference of two one-period averages, centimetres per round, while the
        extrapolation across a stall of the drones' clocks (SITL or a swarm on a loaded
        machine) can misplace one round by a metre. Measured (default_8, 20 % loss, 200 ms,
        two CPU hogs, four flights, against the drones' own x_bar at one instant): worst error
        0.28-0.64 m unfiltered, 0.10-0.27 m as the median of 3; 0.1 s clock bounds and no
        median, 0.28-1.24 m, the single rounds that failed CI's convergence at 80 s."""
        vs = {i: v for i, v in self.vehicles.items() if v.status is not None and not v.lost}
        if not self.edges:
            return
        x, t = {}, []
        for i, v in vs.items():
            age_s = v.status_age_s(now_s, v.compare_clock) + v.one_way_drone_ms / 1000
            x[i] = v.status.x_bar_m + v.status.x_bar_dot_mps * age_s
            t.append(v.status.time_boot_ms / 1000.0 + age_s)
        if not t:
            return
        t_s = statistics.median(t)
        self._raw_gaps.append({(i, j): abs(x[i] - x[j]) for i, j in self.edges
                               if i in x and j in x})
        gaps = {e: statistics.median(g[e] for g in self._raw_gaps if e in g)
                for e in self._raw_gaps[-1]}
        engaged = {i for i, v in vs.items() if v.status.flags & Flags.ENGAGED}
        self.edge_gaps.append((t_s, {e: g for e, g in gaps.items()
                                     if e[0] in engaged and e[1] in engaged}))
        if len(gaps) == len(self.edges):
            self.gap_history.append((t_s, max(gaps.values())))

    def snapshot(self, now_s: float | None = None) -> dict:
        """The station's state as plain data (for the API, status files and tests)."""
        from gcs.core.snapshot import snapshot

        return snapshot(self, time.monotonic() if now_s is None else now_s)

    def max_gap_m(self) -> float | None:
        return self.gap_history[-1][1] if self.gap_history else None

    def status_line(self, elapsed_s: float) -> str:
        """One line a second for ``fgcs station``."""
        vs = self.vehicles
        seen = sum(1 for i in self.cfg.ids if i in vs and not vs[i].lost)
        lost = sorted(v.sysid for v in vs.values() if v.lost)
        gap = self.max_gap_m()
        gap_txt = "-" if gap is None else f"{gap:.2f} m"
        extra = f"  lost {lost}" if lost else ""
        conflicts = sorted(v.sysid for v in vs.values() if v.conflict)
        extra += f"  sysid conflict {conflicts}" if conflicts else ""
        loss = max((link.stats.loss_pct() for link in self.links), default=0.0)
        refused = sum(link.stats.refused_signature for link in self.links)
        if refused:
            causes = refused_causes(refused, *(link.signing for link in self.links))
            extra += f"  refused {refused} ({causes})"
        return (f"t {elapsed_s:6.1f} s  drones {seen}/{len(self.cfg.ids)}  max gap {gap_txt}  "
                f"{self.monitor.state}  relayed {self.relayed}  loss {loss:.1f}%  "
                f"clock x{self.fleet_clock_rate():.2f}{extra}")

    # -- running -----------------------------------------------------------------------------
    async def start(self) -> tuple[str, int]:
        """Open every link; returns the first link's bound address (a udpin's real port)."""
        for link in self.links + self.forwards:
            await link.open()
        if self.db_path is not None:
            from gcs.records.store import Recorder

            self.recorder = Recorder(self.db_path, self.cfg.name)
            self.fleet.listeners.append(self.recorder.record_event)
            for link in self.links + self.forwards:
                self.recorder.record_link(link.describe(),
                                          str(link.tlog.path) if link.tlog else None)
            self.recorder.record_revision(0, "start", "running", self.cfg)
        if not self.links:  # a replay-only app: nothing to listen on
            return ("", 0)
        first = self.links[0]
        return first.bound if isinstance(first, UdpLink) and first.url.scheme == "udpin" else (
            first.url.host, first.url.port)

    async def run(self, stop: asyncio.Event) -> None:
        """Relay at ``relay_hz`` of the drones' clocks, 1 Hz housekeeping, until ``stop``.

        Rounds keep a fixed rate: each is due one period after the previous one was due, not
        one period after it ran. Waiting a period after each round lost the loop's lateness
        every time: under ``stress-ng --cpu 2`` the relay sent 4 690-4 844 values where 80 s
        at 5 Hz over 14 entries are 5 600. A loop more than a period late skips the rounds it
        missed rather than sending them in a burst."""
        next_s = 0.0
        due = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            second = now >= next_s
            if second:
                self._each_second(now)
                self.monitor.update(now, {i for i, v in self.vehicles.items() if not v.lost})
                next_s = now + 1.0
            if now >= due:
                self.relay_once(now)
                period = 1.0 / self.relay_hz / self.fleet_clock_rate()
                due += period
                if due <= now:  # more than a period late: no burst of the missed rounds
                    due = now + period
            if second:
                self._ask_timesync(time.monotonic())  # last: see _ask_timesync
            try:
                await asyncio.wait_for(stop.wait(), max(due - time.monotonic(), 0.0))
            except TimeoutError:
                pass

    def close(self) -> None:
        for link in self.links + self.forwards:
            link.close()
        if self.recorder is not None:
            self.recorder.close()
        self._save_signing()
