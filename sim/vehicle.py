"""A simulated fixed-wing drone as a MAVLink vehicle: autopilot (component 1) + formation agent.

Synchronous: ``step(t_s, dt_s)`` advances the plant under the agent's turn command, ``due(t_s)``
lists the telemetry whose interval has elapsed, ``handle(msg, t_s)`` answers what the station
sends. The asyncio transport is elsewhere (``sim.swarm``). Its clock is simulated time:
``time_boot_ms`` = t, so a swarm run faster than real time stays self-consistent.

Telemetry, MAVLink units at the edge: GLOBAL_POSITION_INT (geodetic from local ENU around the
config's home via pymap3d; hdg and velocities NED), ATTITUDE (yaw from north, clockwise),
VFR_HUD, SYS_STATUS (the simulated sensors present, enabled and healthy), GPS_RAW_INT (3D fix),
BATTERY_STATUS (a pack that drains in an hour), HEARTBEAT (MAV_TYPE_FIXED_WING, custom mode
GUIDED as ArduPlane numbers it) at 1 Hz, FORMATION_STATUS and component 191's own HEARTBEAT
from the agent.
Rates follow MAV_CMD_SET_MESSAGE_INTERVAL (interval us; -1 stops, 0 restores the default),
answered with COMMAND_ACK. TIMESYNC requests are answered (the station's transit estimates).
The autopilot's parameters (read-only), AUTOPILOT_VERSION and FTP NAKs: ``sim.autopilot``.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from airborne.agent import FormationAgent
from airborne.component import (  # noqa: F401 (re-export)
    AgentComponent,
    agent_heartbeat,
    for_agent,
    statustext,
)
from sim.autopilot import AUTOPILOT_COMPID, AutopilotComponent
from sim.dynamics import Unicycles
from wire import formation_dialect as mavlink
from wire.messages import AGENT_COMPID

DEFAULT_INTERVALS_S = {
    "HEARTBEAT": 1.0,
    "AGENT_HEARTBEAT": 1.0,  # the formation component's own (component 191)
    "GLOBAL_POSITION_INT": 0.1,
    "ATTITUDE": 0.1,
    "VFR_HUD": 0.25,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 1.0,
    "BATTERY_STATUS": 1.0,
    "FORMATION_STATUS": 0.1,
}
GUIDED_MODE = 15  # custom_mode: flying its guidance (ArduPlane's GUIDED, as GCSs name it)
S = mavlink
SENSORS = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | S.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE | S.MAV_SYS_STATUS_SENSOR_GPS
           | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | S.MAV_SYS_STATUS_SENSOR_BATTERY)  # no geofence, RC or terrain: none simulated
BATTERY_DRAIN_PCT_PER_S = 100.0 / 3600.0  # an hour's flight
MSG_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in DEFAULT_INTERVALS_S
           if name != "AGENT_HEARTBEAT"}
AGENT_STREAMS = {"FORMATION_STATUS", "AGENT_HEARTBEAT"}


class SimulatedDrone:
    """One drone: plant (N = 1 unicycle), formation agent, telemetry schedule."""

    def __init__(self, sysid: int, agent: FormationAgent, plant: Unicycles,
                 home: tuple[float, float, float]) -> None:
        if plant.px.size != 1:
            raise ValueError("a SimulatedDrone flies one unicycle")
        self.sysid, self.agent, self.plant = sysid, agent, plant
        self.home = home  # lat_deg, lon_deg, alt_m
        self.intervals_s = dict(DEFAULT_INTERVALS_S)
        self._next_s = dict.fromkeys(self.intervals_s, 0.0)
        self.omega = 0.0
        self.t_s = 0.0
        self.component = AgentComponent(agent)
        self.autopilot = AutopilotComponent(sysid, float(plant.airspeed[0]), plant.omega_limit)
        self._handlers = dict.fromkeys(AgentComponent.HANDLES, self.component.handle)
        ap = self.autopilot
        for name, answer in (("PARAM_REQUEST_LIST", ap.param_list),
                             ("PARAM_REQUEST_READ", ap.param_read),
                             ("PARAM_SET", ap.param_set)):  # both components may answer
            self._handlers[name] = (lambda m, t, answer=answer:
                                    self.component.handle(m, t) + answer(m))
        self._handlers.update(COMMAND_LONG=self._on_command, TIMESYNC=self._on_timesync,
                              FILE_TRANSFER_PROTOCOL=lambda m, t: ap.ftp(m))

    # -- simulation --------------------------------------------------------------------------
    def step(self, t_s: float, dt_s: float) -> None:
        """Guidance at ``t_s``, then advance the plant by ``dt_s``."""
        p = self.plant
        vx, vy = p.velocity()
        self.t_s = t_s
        self.omega = self.agent.step(t_s, dt_s, float(p.px[0]), float(p.py[0]), float(vx[0]),
                                     float(vy[0]))
        p.step(np.array([self.omega]), dt_s)

    # -- telemetry ---------------------------------------------------------------------------
    def due(self, t_s: float) -> list[tuple[int, mavlink.MAVLink_message]]:
        """(component, message) pairs whose interval elapsed at ``t_s``."""
        return [(AGENT_COMPID if name in AGENT_STREAMS else AUTOPILOT_COMPID,
                 self.message(name, t_s)) for name in due(self.intervals_s, self._next_s, t_s)]

    def message(self, name: str, t_s: float) -> mavlink.MAVLink_message:
        p = self.plant
        ms = int(t_s * 1000) & 0xFFFFFFFF
        vx, vy = (float(v[0]) for v in p.velocity())
        yaw_rad = (math.pi / 2 - float(p.theta[0])) % (2 * math.pi)  # from north, clockwise
        if name == "HEARTBEAT":  # flying its guidance: GUIDED (ArduPlane's number 15)
            return mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_GENERIC,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED, GUIDED_MODE, mavlink.MAV_STATE_ACTIVE,
                3)
        if name == "GPS_RAW_INT":
            lat_deg, lon_deg, alt_m = pymap3d.enu2geodetic(float(p.px[0]), float(p.py[0]), 0.0,
                                                           *self.home)
            return mavlink.MAVLink_gps_raw_int_message(
                int(t_s * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX, round(float(lat_deg) * 1e7),
                round(float(lon_deg) * 1e7), round(float(alt_m) * 1000), 120, 200,
                round(math.hypot(vx, vy) * 100), round(math.degrees(math.atan2(vx, vy))
                                                       % 360.0 * 100) % 36000, 14)
        if name == "BATTERY_STATUS":
            return mavlink.MAVLink_battery_status_message(
                0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 2500,
                [round(self.battery_v(t_s) * 250)] * 4 + [65535] * 6, 1500, -1, -1,
                self.battery_pct(t_s))
        if name == "GLOBAL_POSITION_INT":
            lat_deg, lon_deg, alt_m = pymap3d.enu2geodetic(float(p.px[0]), float(p.py[0]), 0.0,
                                                           *self.home)
            course_deg = math.degrees(math.atan2(vx, vy)) % 360.0
            return mavlink.MAVLink_global_position_int_message(
                ms, round(float(lat_deg) * 1e7), round(float(lon_deg) * 1e7),
                round(float(alt_m) * 1000), 0, round(vy * 100), round(vx * 100), 0,
                round(course_deg * 100) % 36000)
        if name == "ATTITUDE":
            return mavlink.MAVLink_attitude_message(ms, 0.0, 0.0, yaw_rad, 0.0, 0.0, -self.omega)
        if name == "VFR_HUD":
            ground = math.hypot(vx, vy)
            return mavlink.MAVLink_vfr_hud_message(
                float(p.airspeed[0]), ground, round(math.degrees(yaw_rad)) % 360, 50,
                self.home[2], 0.0)
        if name == "SYS_STATUS":  # what is simulated is present, enabled and healthy
            return mavlink.MAVLink_sys_status_message(
                SENSORS, SENSORS, SENSORS, 500, round(self.battery_v(t_s) * 1000), 1500,
                self.battery_pct(t_s), 0, 0, 0, 0, 0, 0)
        if name == "FORMATION_STATUS":
            return self.agent.status(ms).to_message()
        if name == "AGENT_HEARTBEAT":
            return agent_heartbeat()
        raise ValueError(f"no telemetry message {name!r}")

    def battery_pct(self, t_s: float) -> int:
        """A simulated pack: full at boot, BATTERY_DRAIN_PCT_PER_S of it an hour [%]."""
        return max(0, round(100.0 - BATTERY_DRAIN_PCT_PER_S * t_s))

    def battery_v(self, t_s: float) -> float:
        """4 LiPo cells from 16.8 V full to 14.0 V empty [V]."""
        return 14.0 + 2.8 * self.battery_pct(t_s) / 100.0

    # -- from the station --------------------------------------------------------------------
    def handle(self, msg, t_s: float) -> list[tuple[int, mavlink.MAVLink_message]]:
        """React to one message for this drone; returns replies (component, message)."""
        target = getattr(msg, "target_system", self.sysid)
        if target not in (0, self.sysid):
            return []
        fn = self._handlers.get(msg.get_type())
        return fn(msg, t_s) if fn else []

    def _on_timesync(self, msg, t_s):
        return timesync_reply(msg, t_s)

    def _on_command(self, msg, t_s):
        if msg.command == mavlink.MAV_CMD_FORMATION_ENGAGE and for_agent(msg):
            return self.component.handle(msg, t_s)
        ok, extra = mavlink.MAV_RESULT_UNSUPPORTED, []
        if (msg.command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
                or (msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE
                    and int(msg.param1) == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)):
            ok, extra = mavlink.MAV_RESULT_ACCEPTED, [(AUTOPILOT_COMPID,
                                                       self.autopilot.version(self.sysid))]
        elif msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = next((n for n, i in MSG_IDS.items() if i == int(msg.param1)), None)
            ok = mavlink.MAV_RESULT_DENIED
            if name is not None:
                us = msg.param2
                if us == -1:
                    self.intervals_s[name] = None
                elif us == 0:
                    self.intervals_s[name] = DEFAULT_INTERVALS_S[name]
                elif us > 0:
                    self.intervals_s[name] = us / 1e6
                    self._next_s[name] = t_s
                ok = mavlink.MAV_RESULT_ACCEPTED if us >= -1 else mavlink.MAV_RESULT_DENIED
        ack = mavlink.MAVLink_command_ack_message(msg.command, ok, 0, 0, msg.get_srcSystem(),
                                                  msg.get_srcComponent())
        return [(AUTOPILOT_COMPID, ack), *extra]


def due(intervals_s: dict[str, float | None], next_s: dict[str, float], t_s: float) -> list[str]:
    """Names of the streams whose interval [s] elapsed at ``t_s`` (None: off); advances
    ``next_s``, never bursting to catch up."""
    out = []
    for name, interval in intervals_s.items():
        if interval is None or t_s < next_s[name]:
            continue
        next_s[name] = max(next_s[name] + interval, t_s)
        out.append(name)
    return out


def timesync_reply(msg, t_s: float) -> list[tuple[int, mavlink.MAVLink_message]]:
    """Answer a TIMESYNC request (tc1 = 0) with our clock, ts1 echoed (MAVLink timesync), from
    the autopilot's component."""
    if msg.tc1 != 0:
        return []
    return [(AUTOPILOT_COMPID, mavlink.MAVLink_timesync_message(int(t_s * 1e9), msg.ts1))]
