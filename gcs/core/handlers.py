"""The station's handlers of what vehicles send, one per message name (``Station._handlers``):
heartbeats, formation status (refused when physically impossible), telemetry into each
vehicle's ``telemetry``, TIMESYNC answers and round trips, and the answers that complete the
station's own requests (PARAM_VALUE, FORMATION_ASSIGNMENT_ACK, COMMAND_ACK, STATUSTEXT).

A mixin of ``gcs.core.station.Station``: each handler reads and writes the station's state
(``fleet``, ``monitor``, ``requests``, ``texts``) and gets the vehicle the frame came from.
"""

from __future__ import annotations

import math
import time

from airborne.stock.mapping import mode_name
from gcs.core.fleet import Vehicle, implausible
from wire import formation_dialect as mavlink
from wire.messages import AGENT_COMPID, AssignmentAck, FormationStatus

AUTOPILOTS = {mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot", mavlink.MAV_AUTOPILOT_PX4: "PX4",
              mavlink.MAV_AUTOPILOT_GENERIC: "generic"}


class Handlers:
    def _on_heartbeat(self, v: Vehicle, msg, now_s: float) -> None:
        if msg.get_srcComponent() == AGENT_COMPID:  # a stock drone's agent (airborne.stock)
            v.agent_heartbeat_s = now_s
            return
        v.heartbeat_wall_s = now_s
        v.heartbeat = {"type": msg.type, "autopilot": msg.autopilot, "base_mode": msg.base_mode,
                       "custom_mode": msg.custom_mode, "system_status": msg.system_status,
                       "mode": mode_name(msg.autopilot, msg.custom_mode),
                       "armed": bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
                       "autopilot_name": AUTOPILOTS.get(msg.autopilot, str(msg.autopilot))}

    def _on_status(self, v: Vehicle, msg, now_s: float) -> None:
        status = FormationStatus.from_message(msg)
        why = implausible(v.status, status, self.cfg.gains.v_mps,
                          signed=bool(getattr(msg, "_signed", False)))
        if why is not None:
            v.refused_status += 1
            if v.implausible is None or now_s - v.implausible[0] > 5.0:
                self.fleet.event("implausible", v.sysid, f"drone {v.sysid}: FORMATION_STATUS "
                                 f"refused, {why}: a faulty or spoofed sender")
            v.implausible = (now_s, why)
            return
        v.status = status
        v.observe_clock(v.status.time_boot_ms, now_s)

    def _on_position(self, v: Vehicle, msg, now_s: float) -> None:
        lat_deg, lon_deg, alt_m = msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1e3
        v.telemetry.update(lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m,
                           vn_mps=msg.vx / 100, ve_mps=msg.vy / 100,
                           course_deg=msg.hdg / 100 if msg.hdg != 65535 else None)
        v.position_wall_s = now_s
        self.monitor.on_position(v.sysid, msg.time_boot_ms, lat_deg, lon_deg, now_s,
                                 v.clock_rate, math.atan2(msg.vx, msg.vy))  # vx north, vy east

    def _on_vfr_hud(self, v: Vehicle, msg, now_s: float) -> None:
        v.telemetry.update(airspeed_mps=msg.airspeed, groundspeed_mps=msg.groundspeed)

    def _on_attitude(self, v: Vehicle, msg, now_s: float) -> None:
        v.telemetry.update(roll_rad=msg.roll, yaw_rad=msg.yaw, yawspeed_radps=msg.yawspeed)

    def _on_sys_status(self, v: Vehicle, msg, now_s: float) -> None:
        v.telemetry.update(battery_v=msg.voltage_battery / 1000 if msg.voltage_battery != 65535
                           else None,
                           battery_pct=msg.battery_remaining if msg.battery_remaining >= 0
                           else None,
                           sensors_unhealthy=msg.onboard_control_sensors_enabled
                           & ~msg.onboard_control_sensors_health)

    def _on_gps_raw_int(self, v: Vehicle, msg, now_s: float) -> None:
        v.telemetry.update(gps_fix_type=msg.fix_type,
                           satellites=msg.satellites_visible if msg.satellites_visible != 255
                           else None)

    def _on_battery_status(self, v: Vehicle, msg, now_s: float) -> None:
        if msg.battery_remaining >= 0:
            v.telemetry.update(battery_pct=msg.battery_remaining)

    def _on_timesync(self, v: Vehicle, msg, now_s: float) -> None:
        if msg.tc1 == 0:  # a request to us: answer in our clock
            route = v.primary(now_s)
            if route is not None:
                route.link.send(mavlink.MAVLink_timesync_message(time.monotonic_ns(), msg.ts1),
                                route.key)
            return
        sent = self._timesync.pop(msg.ts1, None)
        if sent is not None and sent[0] == v.sysid:  # ours, answered by that drone
            v.rtt_s.append(now_s - sent[1])

    def _on_param_value(self, v: Vehicle, msg, now_s: float) -> None:
        v.params[msg.param_id] = msg.param_value
        self.requests.answered(("param", v.sysid, msg.param_id), msg.param_value)

    def _on_assignment_ack(self, v: Vehicle, msg, now_s: float) -> None:
        ack = AssignmentAck.from_message(msg)
        self.requests.answered(("assignment", v.sysid, ack.revision), ack)

    def _on_command_ack(self, v: Vehicle, msg, now_s: float) -> None:
        if msg.target_system not in (0, self.sysid):
            return  # another's answer (a stock drone's agent passes its own on)
        self.requests.answered(("command", v.sysid, msg.command), msg.result)

    def _on_statustext(self, v: Vehicle, msg, now_s: float) -> None:
        text = self.texts.receive(v.sysid, msg, now_s)
        if text is None:
            return
        self.requests.statustext(v.sysid, text, now_s)
        self.fleet.event("statustext", v.sysid, f"drone {v.sysid}: {text}")
