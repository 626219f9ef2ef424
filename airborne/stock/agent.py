"""The formation agent for a stock autopilot: between an ArduPlane (or PX4) and the station.

It is the drone's formation component (its sysid, component 191) and a router for the rest:
everything the autopilot sends goes on to the station byte for byte (so the station sees a
stock vehicle's HEARTBEAT, mode and telemetry), everything the station sends to the autopilot
goes on to it, and what the station sends to component 191 (FORMATION_NEIGHBOR, assignments,
FORM_* parameters, MAV_CMD_FORMATION_ENGAGE) is the agent's. The answers to the agent's own
commands go on to the station too (addressed to component 191, the station ignores them), so
the autopilot's sequence numbers arrive without gaps and link loss stays honest.

Each GLOBAL_POSITION_INT from the autopilot (asked for at ``stock.position_hz`` with
SET_MESSAGE_INTERVAL) is one guidance tick on the autopilot's clock (time_boot_ms), so the
agent is as fast as the telemetry and runs at any simulation speed.

Clocks: the agent keeps an estimate of the autopilot's clock (``PeerClock``: bounded by every
fix's time_boot_ms, refined by a TIMESYNC round trip to the autopilot each second), stamps each
FORMATION_NEIGHBOR's arrival in it, and extrapolates the neighbour to the time of its own fix.
It answers the station's TIMESYNC itself (in the autopilot's clock), so the station's transit
estimate is to the agent that consumes the relay. Stamping arrivals with the last fix's time
and letting the autopilot answer the station's TIMESYNC had made every neighbour look ahead by
v (2 L + a fix period) for an autopilot link latency L in wall time: a dead band in the
consensus that grew with SITL's speedup (1.1 / 4.1 m steady at 4x on the real ArduPlane).
The bank is led by the command's delay (``mapping.CommandDelay``), as by the roll lag.

The guidance runs all the time (x_bar and FORMATION_STATUS stay current), commands are sent only
*in control*: engaged by the operator, autopilot in GUIDED (OFFBOARD on PX4), armed, position
fresh, inside the safety limits (``stock``: bank, altitude floor/ceiling, distance from its path
and from home). Engaging a drone that is not ready is refused (COMMAND_ACK DENIED) with a
STATUSTEXT saying why. Leaving GUIDED (operator, RC or failsafe) disengages at once, seen from
the HEARTBEAT or from a mode command routed through; a limit breach, lost telemetry or an
operator disengage while still in GUIDED disengages and sets ``stock.fallback_mode`` (LOITER:
circle where it is, which also clears GUIDED's heading target, which never times out). The agent
never arms, takes off or lands.

"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time

import pymap3d

from airborne.agent import FormationAgent
from airborne.component import AgentComponent, agent_heartbeat, statustext
from airborne.stock import mapping
from formation.config import FormationConfig
from wire import formation_dialect as mavlink
from wire.clock import PeerClock
from wire.links import REMOTE, Link, make_link
from wire.messages import AGENT_COMPID, Flags
from wire.urls import parse_link

log = logging.getLogger(__name__)

WATCHDOG_S = 0.1  # agent monotonic s between housekeeping ticks (the telemetry watchdog)
AP_COMPID = 1
STREAM_REQUESTS = {"GLOBAL_POSITION_INT": None, "ATTITUDE": None, "VFR_HUD": 4.0,
                   "SYS_STATUS": 1.0}  # Hz; None: stock.position_hz
FORMATION_TYPES = {"FORMATION_NEIGHBOR", "FORMATION_ASSIGNMENT"}


def formation_agent(cfg: FormationConfig, sysid: int, dt_hint_s: float) -> FormationAgent:
    d = next(d for d in cfg.drones if d.id == sysid)
    nbrs = tuple(sorted({b for a, b in cfg.graph.edges if a == sysid}
                        | {a for a, b in cfg.graph.edges if b == sysid}))
    return FormationAgent(sysid, cfg.gains.gains(), d.path.spec(), nbrs, dt_hint_s=dt_hint_s)


class StockAgent:
    def __init__(self, cfg: FormationConfig, sysid: int, autopilot_url: str, station_url: str,
                 mapping_name: str | None = None) -> None:
        if sysid not in cfg.ids:
            raise ValueError(f"sysid {sysid} is not a drone of {cfg.name} ({cfg.ids})")
        self.cfg, self.sysid, self.limits = cfg, sysid, cfg.stock
        self.mapping = mapping_name or cfg.stock.mapping
        self.formation = formation_agent(cfg, sysid, 1.0 / cfg.stock.position_hz)
        self.formation.engaged = False  # a stock drone waits for the operator
        self.component = AgentComponent(self.formation)  # assignments, FORM_* parameters
        self.home = (cfg.home.lat_deg, cfg.home.lon_deg, cfg.home.alt_m)
        self.ap: Link = make_link(parse_link(autopilot_url), self._from_autopilot, sysid,
                                  AGENT_COMPID)
        self.station: Link = make_link(parse_link(station_url), self._from_station, sysid,
                                       AGENT_COMPID)
        self.ap_key = REMOTE
        self._opened = False
        self._hb_s = -1.0  # wall second of the last HEARTBEAT to the station
        self._watchdog_s: float | None = None  # agent monotonic s of the last housekeeping
        self.heartbeat: dict | None = None  # the autopilot's last
        self.mode = "unknown"
        self.in_control = False
        self.fix: dict | None = None  # last position fix, ENU + course + speed
        self.last_fix_wall_s: float | None = None
        self.clock = PeerClock()  # the autopilot's clock, seen from here
        self._timesync: dict[int, float] = {}  # ts1 ns -> sent wall s (to the autopilot)
        self.roll_rad = 0.0
        self.guided_p = 5000.0
        self.efficiency = mapping.TurnEfficiency()
        self._last_bank = 0.0
        self.delay = mapping.CommandDelay()  # from a fix to its roll target's arrival
        self._last_gamma = 0.0
        self._next_status_s = 0.0
        self._streams_asked_s: float | None = None
        self.commands_sent = 0
        self.reports: list[str] = []  # every STATUSTEXT the agent sent, for tests and logs

    # -- plumbing ------------------------------------------------------------------------------
    async def open(self) -> None:
        if not self._opened:
            self._opened = True
            await self.ap.open()
            await self.station.open()

    def close(self) -> None:
        self.ap.close()
        self.station.close()

    async def run(self, stop: asyncio.Event) -> None:
        """Heartbeat to the station, stream requests and the telemetry watchdog."""
        await self.open()
        try:
            while not stop.is_set():
                self._housekeeping(time.monotonic())
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), WATCHDOG_S)
        finally:
            self.close()

    @property
    def clock_rate(self) -> float:
        """Autopilot seconds per wall second."""
        return self.clock.rate

    def _housekeeping(self, now: float) -> None:
        if int(now) != int(self._hb_s):  # 1 Hz
            self._hb_s = now
            self.station.send(agent_heartbeat())
            if self.heartbeat is not None:  # the autopilot's clock, by a round trip
                self._timesync = {k: s for k, s in self._timesync.items() if now - s < 5.0}
                ts1 = time.monotonic_ns()
                self._timesync[ts1] = now
                self._to_autopilot(mavlink.MAVLink_timesync_message(0, ts1))
        if self.heartbeat is not None and (self.last_fix_wall_s is None
                                           or now - self.last_fix_wall_s > 2.0 / self.clock_rate):
            if self._streams_asked_s is None or now - self._streams_asked_s > 2.0:
                self._ask_streams(now)
        # a tick that comes late (this process stalled: a loaded companion computer) judges
        # nothing: the fixes that arrived meanwhile are still unread, so the next tick does
        on_time = self._watchdog_s is not None and now - self._watchdog_s < 2.0 * WATCHDOG_S
        self._watchdog_s = now
        stale = (on_time and self.last_fix_wall_s is not None and
                 (now - self.last_fix_wall_s) * self.clock_rate > self.limits.telemetry_timeout_s)
        if self.formation.engaged and stale:
            self.disengage(f"no position from the autopilot for "
                           f"{self.limits.telemetry_timeout_s:g} s", fallback=True)

    def _ask_streams(self, now: float) -> None:
        self._streams_asked_s = now
        for name, hz in STREAM_REQUESTS.items():
            rate = hz or self.limits.position_hz
            self._to_autopilot(mavlink.MAVLink_command_long_message(
                self.sysid, AP_COMPID, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), 1e6 / rate, 0, 0, 0, 0, 0))
        self._to_autopilot(mavlink.MAVLink_param_request_read_message(
            self.sysid, AP_COMPID, b"GUIDED_P", -1))

    def _to_autopilot(self, msg) -> None:
        self.ap.send(msg, self.ap_key)

    def report(self, text: str, severity: int = mavlink.MAV_SEVERITY_WARNING) -> None:
        log.log(logging.WARNING if severity <= mavlink.MAV_SEVERITY_WARNING else logging.INFO,
                "drone %d: %s", self.sysid, text)
        self.reports.append(text)
        for _, m in statustext(severity, text, self.component.text_id()):
            self.station.send(m)

    # -- from the autopilot --------------------------------------------------------------------
    def _from_autopilot(self, msg, link: Link, key, now_s: float) -> None:
        self.ap_key = key
        if msg.get_srcSystem() != self.sysid:
            return  # another vehicle on this link is not ours to route
        kind = msg.get_type()
        if kind == "PARAM_VALUE" and msg.param_id == "GUIDED_P":
            self.guided_p = float(msg.param_value)
        if msg.get_srcComponent() == AP_COMPID:
            handler = {"HEARTBEAT": self._on_heartbeat, "GLOBAL_POSITION_INT": self._on_fix,
                       "ATTITUDE": self._on_attitude, "TIMESYNC": self._on_timesync}.get(kind)
            if handler is not None:
                handler(msg, now_s)
        self.station.send_raw(bytes(msg.get_msgbuf()))

    def _on_heartbeat(self, msg, now_s: float) -> None:
        first = self.heartbeat is None
        self.heartbeat = {"type": msg.type, "autopilot": msg.autopilot,
                          "custom_mode": msg.custom_mode,
                          "armed": bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)}
        self.mode = mapping.mode_name(msg.autopilot, msg.custom_mode)
        if first:
            self._ask_streams(time.monotonic())
        if self.formation.engaged and not self.in_guided:
            self.disengage(f"mode {self.mode}: left GUIDED", fallback=False)

    def _on_attitude(self, msg, now_s: float) -> None:
        self.roll_rad = float(msg.roll)

    def _on_timesync(self, msg, now_s: float) -> None:
        sent = self._timesync.pop(msg.ts1, None) if msg.tc1 != 0 else None
        if sent is not None:  # the autopilot's answer to ours (passed on; the station ignores it)
            self.clock.exchange(msg.tc1 / 1e9, sent, now_s)

    def _on_fix(self, msg, now_s: float) -> None:
        t = msg.time_boot_ms / 1000.0
        wall = now_s
        if self.fix is not None and t <= self.fix["t_s"]:
            return  # a repeat or an older fix
        self.clock.stamped(t, wall)
        self.delay.update(self.clock.now(wall) - t, self.clock.latency_s)
        e, n, _ = pymap3d.geodetic2enu(msg.lat / 1e7, msg.lon / 1e7, self.home[2], *self.home)
        ve, vn = msg.vy / 100.0, msg.vx / 100.0
        course = math.atan2(ve, vn)
        prev = self.fix
        self.fix = {"t_s": t, "e_m": float(e), "n_m": float(n), "alt_m": msg.relative_alt / 1e3,
                    "ve": ve, "vn": vn, "course_rad": course, "speed_mps": math.hypot(ve, vn)}
        self.last_fix_wall_s = wall
        dt = t - prev["t_s"] if prev else 1.0 / self.limits.position_hz
        if prev is not None:
            rate = mapping.wrap_pi(course - prev["course_rad"]) / dt
            self.efficiency.update(rate, self.roll_rad, self.fix["speed_mps"], dt)
        omega = self.formation.step(t, dt, self.fix["e_m"], self.fix["n_m"], ve, vn)
        self._control(omega, dt)
        if t >= self._next_status_s:
            self._next_status_s = t + 0.1
            # stamped when it leaves, x_bar carried over the autopilot link's lag: the station
            # bounds this drone's clock by the stamps, which would miss that lag otherwise
            lag_s = max(self.clock.now(time.monotonic()) - t, 0.0)  # now_s: the fix's arrival
            self.station.send(self.status(msg.time_boot_ms, lag_s).to_message())

    # -- control -------------------------------------------------------------------------------
    @property
    def in_guided(self) -> bool:
        """The autopilot's last HEARTBEAT says GUIDED (OFFBOARD on PX4)."""
        hb = self.heartbeat
        return hb is not None and mapping.in_external_control_mode(hb["autopilot"],
                                                                   hb["custom_mode"])

    def ready(self) -> str | None:
        """Why the drone cannot be (or stay) in control, or None."""
        hb = self.heartbeat
        if hb is None:
            return "no HEARTBEAT from the autopilot"
        if hb["type"] != mavlink.MAV_TYPE_FIXED_WING:
            return f"not a fixed-wing (MAV_TYPE {hb['type']})"
        if not self.in_guided:
            return f"mode {self.mode}, not GUIDED"
        if not hb["armed"]:
            return "not armed"
        if self.fix is None:
            return "no position from the autopilot"
        return self.breach()

    def breach(self) -> str | None:
        f, lim = self.fix, self.limits
        if f is None:
            return None
        if f["alt_m"] < lim.alt_floor_m:
            return f"altitude {f['alt_m']:.0f} m below the floor {lim.alt_floor_m:g} m"
        if f["alt_m"] > lim.alt_ceiling_m:
            return f"altitude {f['alt_m']:.0f} m above the ceiling {lim.alt_ceiling_m:g} m"
        far = math.hypot(f["e_m"], f["n_m"])
        if far > lim.fence_radius_m:
            return f"{far:.0f} m from home, fence {lim.fence_radius_m:g} m"
        off = abs(float(self.formation.guidance.phi[0]))
        if off > lim.fence_margin_m:
            return f"{off:.0f} m from its path, fence {lim.fence_margin_m:g} m"
        return None

    def _control(self, omega: float, dt: float) -> None:
        if not self.formation.engaged:
            self.in_control = False
            return
        why = self.ready()
        if why is not None:
            self.disengage(why, fallback=self.in_guided)
            return
        self.in_control = True
        f = self.fix
        max_bank = math.radians(self.limits.max_bank_deg)
        bank = mapping.bank_for_turn(omega, f["speed_mps"], self.efficiency.value, max_bank)
        lead_s = self.cfg.sim.arduplane.roll_tau_s + self.delay.value
        lead = bank + lead_s * (bank - self._last_bank) / dt
        self._last_bank = bank
        bank = max(-max_bank, min(max_bank, lead))
        ms = int(f["t_s"] * 1000)
        if self.mapping == "attitude":
            self._to_autopilot(mapping.attitude_target(ms, self.sysid, bank))
        else:
            target = (mapping.lead_heading_deg(f["course_rad"], bank, self.guided_p)
                      if self.mapping == "heading" else self._field_course_deg(dt))
            self._to_autopilot(mapping.change_heading(self.sysid, target,
                                                      mapping.G * math.tan(max_bank)))
        self.commands_sent += 1

    def _field_course_deg(self, dt: float) -> float:
        """The guiding field's own course [deg, NED] (``heading_field``: the plain mapping,
        kept to measure against): f = alpha t + b n on the path's frame (``guidance.gvf``)."""
        g, k = self.formation.guidance, self.formation.gains
        ev = g.ev
        gamma = float(g.gamma[0])
        gamma_dot = (gamma - self._last_gamma) / dt
        self._last_gamma = gamma
        gx, gy = float(ev.gx[0]), float(ev.gy[0])
        s = math.hypot(gx, gy) or 1.0
        b = (gamma_dot - k.k_e * (float(ev.phi[0]) - gamma)) / s
        alpha = math.sqrt(max(k.v * k.v - b * b, 0.0))
        fe, fn = alpha * gy / s + b * gx / s, -alpha * gx / s + b * gy / s
        return math.degrees(math.atan2(fe, fn)) % 360.0

    def engage(self) -> str | None:
        """Operator's engage: None if accepted, else why not."""
        why = self.ready()
        if why is not None:
            self.report(f"engage refused: {why}")
            return why
        self.formation.engaged = True
        if self.limits.cruise_mps is not None:
            self._to_autopilot(mavlink.MAVLink_command_long_message(
                self.sysid, AP_COMPID, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0,
                self.limits.cruise_mps, 0, 0, 0, 0, 0))
        self.report("formation engaged", mavlink.MAV_SEVERITY_INFO)
        return None

    def disengage(self, why: str, fallback: bool) -> None:
        was = self.formation.engaged
        self.formation.engaged = False
        self.in_control = False
        if not was:
            return
        mode = self.limits.fallback_mode
        if fallback and mode is not None:
            self._to_autopilot(mavlink.MAVLink_command_long_message(
                self.sysid, AP_COMPID, mavlink.MAV_CMD_DO_SET_MODE, 0,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                getattr(mavlink, f"PLANE_MODE_{mode}"), 0, 0, 0, 0, 0))
            why += f"; {mode} set"
        self.report(f"formation disengaged: {why}")

    def status(self, time_boot_ms: int, lag_s: float = 0.0):
        """FORMATION_STATUS of the fix at ``time_boot_ms``, carried forward by ``lag_s`` [s of
        the autopilot's clock] to when it is sent."""
        s = self.formation.status(time_boot_ms)
        flags = s.flags | Flags.STOCK_AUTOPILOT | (Flags.IN_CONTROL if self.in_control else 0)
        return dataclasses.replace(
            s, flags=flags, time_boot_ms=(time_boot_ms + round(lag_s * 1000)) & 0xFFFFFFFF,
            x_bar_m=s.x_bar_m + s.x_bar_dot_mps * lag_s,
            rear_m=s.rear_m + max(s.rear_rate_mps, self.formation.gains.advance_floor) * lag_s,
            rear_age_s=s.rear_age_s + lag_s)

    # -- from the station ----------------------------------------------------------------------
    def _from_station(self, msg, link: Link, key, now_s: float) -> None:
        kind = msg.get_type()
        if getattr(msg, "target_system", self.sysid) not in (0, self.sysid):
            return
        comp = getattr(msg, "target_component", None)
        t = self.clock.now(now_s)  # arrival, in the autopilot's clock
        if kind == "TIMESYNC":  # answered here: the station's transit is to this agent
            if msg.tc1 == 0 and self.clock.known:  # in the autopilot's clock, as it leaves
                tc1 = self.clock.now(time.monotonic())
                self.station.send(mavlink.MAVLink_timesync_message(int(tc1 * 1e9), msg.ts1))
            return
        engage = kind == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_FORMATION_ENGAGE
        if engage and comp in (0, AGENT_COMPID):
            self._on_engage(msg)
            return
        if kind in FORMATION_TYPES or (comp in (0, AGENT_COMPID) and kind.startswith("PARAM_")):
            for _, reply in self.component.handle(msg, t):
                self.station.send(reply)
            if kind in FORMATION_TYPES or comp == AGENT_COMPID:
                return
        if comp == AGENT_COMPID:
            return  # nothing else is the agent's
        if kind in ("COMMAND_LONG", "COMMAND_INT") and msg.command == mavlink.MAV_CMD_DO_SET_MODE \
                and self.formation.engaged and int(msg.param2) != mapping.ARDUPLANE_GUIDED:
            self.disengage(f"the operator set mode {int(msg.param2)}", fallback=False)
        self.ap.send_raw(bytes(msg.get_msgbuf()), self.ap_key)

    def _on_engage(self, msg) -> None:
        result = mavlink.MAV_RESULT_DENIED
        if msg.param1 == 1.0:
            result = mavlink.MAV_RESULT_ACCEPTED if self.engage() is None else result
        elif msg.param1 == 0.0:
            self.disengage("by the operator", fallback=self.in_guided)
            result = mavlink.MAV_RESULT_ACCEPTED
        self.station.send(mavlink.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
