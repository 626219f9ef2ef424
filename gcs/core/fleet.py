"""The vehicle registry: one entry per sysid, the routes (link, peer) it is heard on.

Redundant link or conflict: the same sysid heard on two routes is either one vehicle on two
links (e.g. a radio and an LTE modem: the same frames, same sequence numbers and checksums,
arrive on both) or two vehicles claiming one sysid (different frames on each). Every frame is
checked against the vehicle's frames of the last ``DEDUP_WINDOW_S``: a copy is counted for its
route and dropped, so a redundant link never doubles a message. Once a second, with two
routes active, copies seen mean *redundant*; none at all from two busy routes for two seconds
running means a *conflict*: reported, and that sysid is no longer relayed (its values would
mix two aircraft), until one of the routes falls silent.

A restarted drone appears as a new route (new source port) while the old one is silent: it is
simply followed. Sending uses the vehicle's *primary* route: among the routes heard in the last
``ROUTE_ACTIVE_S``, the one with the least sequence loss, then the most recent.

Clocks: each vehicle's clock (``wire.clock.PeerClock``) is bounded by the time_boot_ms
of its FORMATION_STATUS against their arrival (not by TIMESYNC midpoints: a link slower one way
than the other, as under fault injection on the station's sends, would bias them by half the
difference); ``clock_rate`` is drone s per wall s; ``one_way_s`` is half the least TIMESYNC
round trip of the last 8 [wall s].

Two estimates of that clock, for two questions. The relay asks "how old is this value *now*"
(``drone_now_s``): an absolute age, so its bounds come from the last 0.1 s only, which a stall
of the drone's clock (SITL or a swarm on a loaded machine) cannot carry ahead. Comparing drones
("where is each one at this instant", the station's gap measurement) asks for the *difference*
between two drones' clocks: a stall that every drone of a swarm shares cancels there, and what
does not cancel is each drone's arrival jitter, which a bound over a longer span filters
(``compare_clock``, ``COMPARE_SPAN_S``). Measured (default_8, 20 % loss, 200 ms delay, two CPU
hogs, error of the measured max edge gap against the drones' own x_bar at one instant): with
the 0.1 s span p95 0.10-0.32 m, worst 0.17-1.18 m, which read as "not converged" on a
formation holding 0.4 m; with 1 s p95 0.03-0.15 m, worst 0.10-0.49 m.
"""

from __future__ import annotations

import logging
import math
import statistics
from collections import deque
from dataclasses import dataclass, field

from wire import formation_dialect as mavlink
from wire.clock import PeerClock
from wire.links import Link
from wire.messages import FormationStatus

log = logging.getLogger(__name__)
# events that mean something is wrong are warnings; the rest (joins, routes, edits, and the
# alerts' raised/cleared, which repeat what those events said) info
EVENT_LEVELS = {k: logging.WARNING for k in (
    "lost", "conflict", "implausible", "unknown_drone", "bad_value", "statustext_dropped")}

DEDUP_WINDOW_S = 2.0
UNKNOWN_AFTER_S = 2.0  # a sysid heard only from a GCS component is named unknown after this
ROUTE_ACTIVE_S = 2.0
COMPARE_SPAN_S = 1.0  # local s of arrivals bounding the clock used to compare drones
BUSY_FRAMES = 5  # frames a route must carry in a second to judge redundancy / conflict


@dataclass
class GroundStation:
    """A peer that said it is a ground station (HEARTBEAT type GCS: QGroundControl, MAVProxy):
    listed on its link, never a vehicle (not "unknown", never lost, no TIMESYNC, no relay)."""

    sysid: int
    compid: int
    link: str
    addr: object
    last_s: float  # station monotonic s of its last frame
    frames: int = 0


@dataclass
class Route:
    link: Link
    key: object
    last_s: float = 0.0
    frames: int = 0
    copies: int = 0  # frames that were copies of one already heard on another route
    window_frames: int = 0  # since the last evaluation
    window_copies: int = 0

    @property
    def name(self) -> str:
        if isinstance(self.key, tuple):  # a udpin peer: its address
            return f"{self.link.describe()} from {self.key[0]}:{self.key[1]}"
        return self.link.describe()


@dataclass
class Vehicle:
    """What the station knows of one sysid."""

    sysid: int
    in_config: bool = True
    routes: dict[tuple[str, object], Route] = field(default_factory=dict)
    heartbeat_wall_s: float | None = None
    agent_heartbeat_s: float | None = None  # a stock drone's agent (component 191)
    heartbeat: dict = field(default_factory=dict)  # type, autopilot, base_mode, custom_mode...
    telemetry: dict = field(default_factory=dict)  # lat_deg, lon_deg, alt_m, speeds, attitude
    params: dict[str, float] = field(default_factory=dict)  # PARAM_VALUEs heard
    position_wall_s: float | None = None
    status: FormationStatus | None = None
    clock: PeerClock = field(default_factory=PeerClock)  # the drone's clock, seen from here
    compare_clock: PeerClock = field(  # the same, steadier across drones (see module docstring)
        default_factory=lambda: PeerClock(span_s=COMPARE_SPAN_S))
    rtt_s: deque = field(default_factory=lambda: deque(maxlen=8))
    messages_in: int = 0
    bytes_in: int = 0
    messages_out: int = 0
    last_wall_s: float = 0.0
    rate_hz: float = 0.0  # messages per wall second, over the last evaluation
    _rate_mark: tuple[float, int] | None = None
    lost: bool = False
    rejoins: int = 0
    redundant: bool = False
    conflict: str | None = None
    implausible: tuple[float, str] | None = None  # (station s, why) of the last refused status
    refused_status: int = 0  # FORMATION_STATUS refused as physically impossible
    first_wall_s: float = 0.0
    unknown_pending: str | None = None  # link of a not-yet-named sysid (see Fleet.on_frame)
    _conflict_streak: int = 0
    _recent: dict = field(default_factory=dict)  # frame key -> (route key, wall s)

    @property
    def addr(self):
        """Peer key of the most recently heard route (a udpin peer's address)."""
        r = max(self.routes.values(), key=lambda r: r.last_s, default=None)
        return None if r is None else r.key

    def held_ms(self, now_wall_s: float) -> int:
        """Age of the last status in this drone's clock, now: its clock estimated from the
        least delayed recent arrivals (``drone_now_s``) minus the status's time_boot_ms."""
        return round(self.status_age_s(now_wall_s) * 1000)

    def status_age_s(self, now_wall_s: float, clock: PeerClock | None = None) -> float:
        """Age of the last status [s of this drone's clock] on ``clock`` (the relay's
        ``clock`` unless given; ``compare_clock`` to compare drones), never negative."""
        if self.status is None:
            return 0.0
        return max(self.drone_now_s(now_wall_s, clock) - self.status.time_boot_ms / 1000, 0.0)

    def drone_now_s(self, now_wall_s: float, clock: PeerClock | None = None) -> float:
        """This drone's clock now [s], from its recent FORMATION_STATUS stamps
        (``PeerClock``, ``self.clock`` unless given): the tightest of the bounds each arrival
        sets, advanced at the clock rate, so a burst of queued statuses processed late does
        not make them look young (which, taken from the arrival time, biased gaps by
        v x queueing: 1-2 m under load)."""
        clock = self.clock if clock is None else clock
        if not clock.known:
            return self.status.time_boot_ms / 1000 if self.status else 0.0
        return clock.now(now_wall_s)

    @property
    def clock_rate(self) -> float:
        """Drone seconds per wall second."""
        return self.clock.rate

    @property
    def one_way_s(self) -> float:
        """Half the least of the last 8 TIMESYNC round trips [station s]: the link's own
        latency. A round trip that waited in a queue (this station busy, the drone's loop
        late) says how busy something was, not how long a relayed value spends on the way;
        the median of them overstated the transit under load and biased every neighbour."""
        return min(self.rtt_s) / 2 if self.rtt_s else 0.0

    @property
    def one_way_drone_ms(self) -> float:
        return self.one_way_s * self.clock_rate * 1000

    def primary(self, now_s: float) -> Route | None:
        if len(self.routes) == 1:  # the usual case, on the relay's hot path
            return next(iter(self.routes.values()))
        active = [r for r in self.routes.values() if now_s - r.last_s < ROUTE_ACTIVE_S]
        if not active:
            return max(self.routes.values(), key=lambda r: r.last_s, default=None)
        return min(active, key=lambda r: (round(r.link.stats.loss_pct(self.sysid)), -r.last_s))

    def observe_clock(self, time_boot_ms: int, now_s: float) -> None:
        self.clock.stamped(time_boot_ms / 1000.0, now_s)
        self.compare_clock.stamped(time_boot_ms / 1000.0, now_s)


STATUS_SPEED_FACTOR = 3.0  # x-bar may move at most this many times v ...
STATUS_SLACK_M = 5.0  # ... plus this much, between two statuses of one revision


def implausible(old, new, v_mps: float, signed: bool) -> str | None:
    """Why ``new`` (a FORMATION_STATUS) cannot follow ``old`` from the same drone, or None.

    Non-finite values are refused on every link. On unsigned links a status whose x_bar moved
    farther than ``STATUS_SPEED_FACTOR`` v dt + ``STATUS_SLACK_M`` since the drone's last one
    (same revision, its clock moved on by 0-10 s) is refused: anyone can claim a sysid there,
    and a claimed x_bar of 654 321 m was relayed to the real drone's neighbours at 4 Hz. A new
    revision, a reboot or a long silence starts the history again; signing stops a determined
    spoofer, this only stops the crude one."""
    values = (new.x_m, new.x_bar_m, new.x_bar_dot_mps, new.amplitude_m, new.e_m)
    if not all(math.isfinite(x) for x in values):
        return "a value is not finite"
    if signed or old is None or new.revision != old.revision:
        return None
    dt = (new.time_boot_ms - old.time_boot_ms) / 1000.0
    if not 0.0 < dt <= 10.0:
        return None
    allowed = STATUS_SPEED_FACTOR * v_mps * dt + STATUS_SLACK_M
    moved = abs(new.x_bar_m - old.x_bar_m)
    if moved > allowed:
        return f"x_bar moved {moved:.0f} m in {dt:.2f} s (at most {allowed:.0f} m at {v_mps:g} m/s)"
    return None


class Fleet:
    """Vehicles by sysid, with route bookkeeping and the events it noticed."""

    def __init__(self, config_ids: list[int], lost_after_s: float = 3.0) -> None:
        self.config_ids = list(config_ids)
        self.lost_after_s = lost_after_s  # of drone time
        self.vehicles: dict[int, Vehicle] = {}
        self.events: list[tuple[str, int, str]] = []  # (kind, sysid, text): the last 1000
        self.events_total = 0  # every event ever: events[k] is number events_total - len + k
        self.sysid_zero = 0  # frames claiming sysid 0 (broadcast), dropped
        self.listeners: list = []  # called with each new event (the session recorder)
        self.ground_stations: dict[tuple[int, int], GroundStation] = {}

    def event(self, kind: str, sysid: int, text: str, level: int | None = None) -> None:
        log.log(level or EVENT_LEVELS.get(kind, logging.INFO), "%s: %s", kind, text)
        self.events.append((kind, sysid, text))
        self.events_total += 1
        del self.events[:-1000]
        for listener in self.listeners:
            listener(kind, sysid, text)

    def on_frame(self, msg, link: Link, key, now_s: float) -> Vehicle | None:
        """Book one decoded frame; returns its vehicle, or None for a redundant copy."""
        sysid = msg.get_srcSystem()
        if sysid == 0:  # MAVLink's broadcast id: no vehicle has it, never registered
            self.sysid_zero += 1
            return None
        if self._ground_station(msg, sysid, link, key, now_s):
            return None
        v = self.vehicles.get(sysid)
        if v is None:
            v = self.vehicles[sysid] = Vehicle(sysid, sysid in self.config_ids)
            v.first_wall_s = now_s
            if not v.in_config:
                if msg.get_srcComponent() == mavlink.MAV_COMP_ID_MISSIONPLANNER:
                    v.unknown_pending = link.name  # a ground station's component: wait for
                else:  # its heartbeat to say what it is (evaluate names it after 2 s)
                    self._unknown(v, link.name)
        rkey = (link.name, key)
        route = v.routes.get(rkey)
        if route is None:
            route = v.routes[rkey] = Route(link, key)
            if len(v.routes) > 1:
                self.event("new_route", sysid, f"sysid {sysid} also heard on {route.name}")
        route.last_s = now_s
        route.frames += 1
        route.window_frames += 1
        fkey = (msg.get_srcComponent(), msg.get_seq(), msg.get_msgId(), msg.get_crc())
        seen = v._recent.get(fkey)
        if seen is not None and seen[0] != rkey and now_s - seen[1] < DEDUP_WINDOW_S:
            route.copies += 1
            route.window_copies += 1
            return None
        v._recent[fkey] = (rkey, now_s)
        if len(v._recent) > 4096:
            cutoff = now_s - DEDUP_WINDOW_S
            v._recent = {k: t for k, t in v._recent.items() if t[1] >= cutoff}
        if v.lost:
            v.lost = False
            v.rejoins += 1
            self.event("rejoined", sysid, f"drone {sysid} is back on {route.name}")
        v.last_wall_s = now_s
        v.messages_in += 1
        v.bytes_in += len(msg.get_msgbuf())
        return v

    def _unknown(self, v: Vehicle, link_name: str) -> None:
        v.unknown_pending = None
        self.event("unknown_drone", v.sysid, f"sysid {v.sysid} on {link_name} is not in the "
                   f"config ({self.config_ids}): tracked, never relayed")

    def _ground_station(self, msg, sysid: int, link: Link, key, now_s: float) -> bool:
        """Book a ground station's frame; True if it is one (its frames are not a vehicle's)."""
        gkey = (sysid, msg.get_srcComponent())
        gs = self.ground_stations.get(gkey)
        if gs is None:
            if msg.get_type() != "HEARTBEAT" or msg.type != mavlink.MAV_TYPE_GCS:
                return False
            gs = self.ground_stations[gkey] = GroundStation(sysid, gkey[1], link.name, key,
                                                            now_s)
            v = self.vehicles.get(sysid)
            if v is not None and not v.in_config and v.status is None:
                del self.vehicles[sysid]  # heard before its heartbeat said what it is
            self.event("ground_station", sysid, f"ground station {sysid}:{gkey[1]} on "
                       f"{link.name}: a peer, not a drone")
        gs.link, gs.addr, gs.last_s = link.name, key, now_s
        gs.frames += 1
        return True

    def clock_rate(self) -> float:
        rates = [v.clock_rate for v in self.vehicles.values() if v.status is not None]
        return statistics.median(rates) if rates else 1.0

    def check_lost(self, now_s: float) -> list[int]:
        """Mark vehicles silent for ``lost_after_s`` of drone time lost; returns new ones.

        The silence is counted up to what the station has read (``Link.read_through``), not to
        now: frames waiting unread on a vehicle's link may be its own. A swarm at 8x on a
        machine that could not keep up backed the station's socket up past the 0.4 s of wall
        time that is, and live drones flapped lost and found (README, "Clock-true stock
        path"). Never more than twice the limit in all, so a station that never catches up
        still says so. (Waiting while the link was merely behind, as a first try did, kept a
        killed drone of eight on one socket 6.2 s from being called lost, not 3: the others'
        frames never let the socket empty on a loaded machine.)"""
        limit = self.lost_after_s / self.clock_rate()
        newly = []
        for v in self.vehicles.values():
            if v.lost or now_s - v.last_wall_s <= limit:
                continue
            read_s = min((r.link.read_through(now_s) for r in v.routes.values()),
                         default=now_s)
            if read_s - v.last_wall_s <= limit and now_s - v.last_wall_s <= 2 * limit:
                continue  # its newer frames may wait unread: judged once they are read
            v.lost = True
            newly.append(v.sysid)
            self.event("lost", v.sysid, f"drone {v.sysid} silent for "
                        f"{self.lost_after_s:g} s: lost")
        return newly

    def evaluate(self, now_s: float) -> list[int]:
        """Once a second: lost vehicles, redundancy, conflicts. Returns sysids newly lost."""
        newly = self.check_lost(now_s)
        for v in self.vehicles.values():
            if v.unknown_pending is not None and now_s - v.first_wall_s > UNKNOWN_AFTER_S:
                self._unknown(v, v.unknown_pending)
            if v._rate_mark is not None and now_s > v._rate_mark[0]:
                v.rate_hz = (v.messages_in - v._rate_mark[1]) / (now_s - v._rate_mark[0])
            v._rate_mark = (now_s, v.messages_in)
            busy = [r for r in v.routes.values() if r.window_frames >= BUSY_FRAMES]
            if len(busy) >= 2:
                copies = sum(r.window_copies for r in busy)
                if copies:
                    if not v.redundant:
                        self.event("redundant", v.sysid, f"drone {v.sysid} on redundant "
                                    f"links: {', '.join(r.name for r in busy)}")
                    v.redundant, v._conflict_streak = True, 0
                    v.conflict = None
                else:
                    v._conflict_streak += 1
                    if v._conflict_streak >= 2 and v.conflict is None:
                        v.conflict = ", ".join(r.name for r in busy)
                        self.event("conflict", v.sysid, f"two vehicles claim sysid {v.sysid}"
                                    f" ({v.conflict}): not relayed until one goes silent")
            elif v.conflict is not None and len(busy) <= 1 and all(
                    now_s - r.last_s > ROUTE_ACTIVE_S for r in v.routes.values()
                    if r not in busy):
                v.conflict, v._conflict_streak = None, 0
                self.event("conflict_cleared", v.sysid, f"sysid {v.sysid}: one route left")
            for r in v.routes.values():
                r.window_frames = r.window_copies = 0
        return newly
