r"""A simulated stock ArduPlane: no formation code, only what ArduPlane documents and does over
MAVLink, so the stock-autopilot agent (``airborne.stock``) is tested against its behaviour.

Plant (ENU, heading psi [rad] from east CCW, bank phi [rad], right wing down positive):

.. math:: \dot\phi = (\phi_{nav} - \phi)/\tau_\phi,\qquad
          \dot\psi = -\eta\, g \tan\phi / V,\qquad \dot p = V(\cos\psi, \sin\psi) + w

with ``turn_efficiency`` eta (0.7 was measured on a real plane: it turns slower than g tan(phi)/V,
so an agent must close its loop on measured course), altitude held by a first-order loop, and
the airspeed held by a TECS-like loop on the *indicated* airspeed ``V - b``:

.. math:: e = V^* - (V - b),\qquad \dot V = e/\tau_V + I - d(\phi),\qquad \dot I = e / (\tau_V T)

with ``b`` the plane's airspeed-sensor bias (the config's ``airspeed_offset_mps``: it holds
AIRSPEED_CRUISE indicated and flies that much faster or slower), tau_V = 2 s, T =
``tecs_time_const_s`` (TECS_TIME_CONST, 5 s), I the throttle integrator (bounded as the
throttle is) and d(phi) = 0.15 g (1/cos(phi) - 1) the induced drag of a bank's load factor: a
turn bleeds speed and the integrator wins it back over ~T, an oscillation costs a little
mean speed at first and none once I has settled. VFR_HUD reports the indicated airspeed.

Position as ArduPlane reports it: GPS fixes at ``gps_hz`` reach the EKF ``gps_latency_s`` (plus
up to ``gps_jitter_s``) late; GLOBAL_POSITION_INT is the EKF's output, the last fix that has
arrived carried forward to now with the current velocity (its output predictor), so in a turn
the reported position is off by what the velocity change over the latency makes. Modelled as
well: wind (steady and gusts, ``sim.wind``), the roll lag, the airspeed bias above. Not modelled:
TECS's pitch channel (height is traded for speed nowhere: altitude holds on its own loop), the
EKF's own errors, GPS noise, sensor failures, the scheduler's timing. Reached over UDP
(``udpin:`` of its agent) or over TCP (it listens, as SITL does: ``sim.swarm``).

ArduPlane behaviour implemented (4.x, ``ArduPlane/mode_guided.cpp`` and ``GCS_MAVLink_Plane``):

- HEARTBEAT: MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode = PLANE_MODE number;
  telemetry only as asked with MAV_CMD_SET_MESSAGE_INTERVAL (heartbeat at 1 Hz regardless).
- Modes by MAV_CMD_DO_SET_MODE (COMMAND_LONG or _INT, param1 custom-mode flag, param2 number)
  or SET_MODE. Every mode change clears the GUIDED overrides (attitude, heading, speed);
  GUIDED -> GUIDED is a no-op that clears nothing. Entering GUIDED or LOITER loiters around
  the current position (WP_LOITER_RAD), RTL and AUTO around home; manual and FBW modes fly
  wings level (sticks centred).
- In GUIDED: SET_ATTITUDE_TARGET roll (ArduPlane's type_mask reading: the mask is inverted and
  ``q`` gives roll when the roll-rate bit is clear; with the attitude-ignore bit also clear,
  pitch and yaw are forced from ``q`` too, so a roll-only target sent without bit 7 forces
  pitch 0 and the plane slows to ~12 m/s), held 3 s then back to loitering; otherwise
  MAV_CMD_GUIDED_CHANGE_HEADING (param1 0 course / 1 heading, param2 deg, param3 lateral
  accel limit), a P loop of GUIDED_P [cd of bank per rad of error]; MAV_CMD_GUIDED_CHANGE_SPEED
  within AIRSPEED_MIN..MAX; MAV_CMD_DO_REPOSITION as COMMAND_INT only; SET_POSITION_TARGET_
  GLOBAL_INT applies altitude only. The GUIDED_CHANGE_* commands answer FAILED outside GUIDED.
- Arming refused for ``boot_arming_delay_s`` after boot; disarming in flight refused unless
  forced (param2 21196). It starts airborne, armed, in ``mode``.
- Parameters ROLL_LIMIT_DEG, AIRSPEED_CRUISE, AIRSPEED_MIN, AIRSPEED_MAX, GUIDED_P,
  WP_LOITER_RAD over PARAM_*.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from formation.sections import ArduPlaneSim
from sim.dynamics import Wind
from sim.vehicle import due, timesync_reply
from wire import formation_dialect as mavlink

G = 9.80665
COMPID = 1
MODES = {m: e.name.removeprefix("PLANE_MODE_") for m, e in mavlink.enums["PLANE_MODE"].items()
         if m < mavlink.PLANE_MODE_ENUM_END}
GUIDED, LOITER, RTL, AUTO, CIRCLE, FBWA = 15, 12, 11, 10, 1, 5
LOITERING = {GUIDED, LOITER, RTL, AUTO, CIRCLE}
OVERRIDE_TIMEOUT_S = 3.0
SPEED_TAU_S = 2.0  # the airspeed loop's proportional time constant [s]
THROTTLE_I_MAX = 0.3 * G  # the throttle integrator's authority [m/s^2]
STREAMS = {n: getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in
           ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SYS_STATUS")}
R = mavlink


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class ArduPlane:
    """One simulated ArduPlane (component 1), stepped like ``sim.vehicle.SimulatedDrone``."""

    def __init__(self, sysid: int, pose: tuple[float, float, float], airspeed_mps: float,
                 home: tuple[float, float, float], wind: Wind, p: ArduPlaneSim,
                 mode: int = FBWA, remote: tuple[str, int] | None = None,
                 airspeed_bias_mps: float = 0.0) -> None:
        """``airspeed_mps`` is AIRSPEED_CRUISE (indicated); it flies ``airspeed_bias_mps``
        faster than it reads."""
        self.sysid, self.home, self.wind, self.cfg = sysid, home, wind, p
        self.px, self.py, self.psi = (float(v) for v in pose)
        self.phi = 0.0
        self.bias_mps = float(airspeed_bias_mps)
        self.v = float(airspeed_mps) + self.bias_mps  # true airspeed [m/s]
        self.throttle_i = 0.0  # the speed loop's integrator [m/s^2]
        self.alt_m = self.alt_target_m = p.alt_m
        self.remote = remote  # where its telemetry goes (SITL's --out): the agent's udpin
        self.params = {"ROLL_LIMIT_DEG": p.roll_limit_deg, "AIRSPEED_CRUISE": airspeed_mps,
                       "AIRSPEED_MIN": p.airspeed_min_mps, "AIRSPEED_MAX": p.airspeed_max_mps,
                       "GUIDED_P": 5000.0, "WP_LOITER_RAD": 60.0}
        self.armed, self.mode, self.t_s = True, mode, 0.0
        self.intervals_s: dict[str, float | None] = dict.fromkeys(STREAMS)
        self.intervals_s["HEARTBEAT"] = 1.0
        self._next_s = dict.fromkeys(self.intervals_s, 0.0)
        self.listen: tuple[str, int] | None = None  # a TCP port the agent connects to (SITL)
        self._gps_rng = np.random.default_rng(sysid)
        self._gps_next_s = 0.0
        self._gps: list[tuple[float, float, float, float]] = []  # (delivered, t, e, n)
        self.commands_seen: list[str] = []  # what it obeyed, for tests
        self.max_forced_roll_deg = 0.0  # largest roll target received, for tests
        self._clear_overrides()
        self.loiter_centre = (self.px, self.py)
        self._handlers = {"COMMAND_LONG": self._on_command, "COMMAND_INT": self._on_command,
                          "SET_MODE": self._on_set_mode, "SET_ATTITUDE_TARGET": self._on_att,
                          "SET_POSITION_TARGET_GLOBAL_INT": self._on_pos_target,
                          "PARAM_REQUEST_LIST": self._on_param_list,
                          "PARAM_REQUEST_READ": self._on_param_read,
                          "PARAM_SET": self._on_param_set, "TIMESYNC": self._on_timesync}

    # -- modes ---------------------------------------------------------------------------------
    def _clear_overrides(self) -> None:
        self.forced_roll = self.forced_pitch = None  # (value rad, t_s received)
        self.heading_target = None  # (type, rad NED, accel limit m/s^2)
        self.speed_target = None

    def set_mode(self, mode: int) -> bool:
        if mode not in MODES:
            return False
        if mode == self.mode:
            return True  # GUIDED -> GUIDED: nothing is cleared
        self._clear_overrides()
        self.mode = mode
        self.loiter_centre = (0.0, 0.0) if mode in (RTL, AUTO) else (self.px, self.py)
        return True

    @property
    def roll_limit_rad(self) -> float:
        return math.radians(self.params["ROLL_LIMIT_DEG"])

    # -- plant ---------------------------------------------------------------------------------
    def _fresh(self, forced) -> bool:
        return forced is not None and self.t_s - forced[1] < OVERRIDE_TIMEOUT_S

    def course_rad(self) -> float:
        """Course over ground, NED (from north, clockwise)."""
        vx, vy = self.ground_velocity()
        return math.atan2(vx, vy)

    def ground_velocity(self) -> tuple[float, float]:
        return (self.v * math.cos(self.psi) + float(self.wind.wx[0]),
                self.v * math.sin(self.psi) + float(self.wind.wy[0]))

    def nav_roll(self) -> float:
        lim = self.roll_limit_rad
        if self.mode == GUIDED and self._fresh(self.forced_roll):
            return max(-lim, min(lim, self.forced_roll[0]))
        if self.mode == GUIDED and self.heading_target is not None:
            kind, target, accel = self.heading_target
            now = self.course_rad() if kind == 0 else (math.pi / 2 - self.psi)
            bank_lim = min(math.atan(accel / G), lim) if accel > 0 else lim
            bank = self.params["GUIDED_P"] / 100.0 * math.radians(1) * wrap_pi(target - now)
            return max(-bank_lim, min(bank_lim, bank))
        if self.mode in LOITERING:
            return self._loiter_roll(lim)
        return 0.0  # manual / fly-by-wire with sticks centred: wings level

    def _loiter_roll(self, lim: float) -> float:
        """A clockwise circle of WP_LOITER_RAD around the loiter centre."""
        rx, ry = self.px - self.loiter_centre[0], self.py - self.loiter_centre[1]
        d = math.hypot(rx, ry) or 1e-6
        radius = self.params["WP_LOITER_RAD"]
        tx, ty = ry / d, -rx / d  # clockwise tangent (ENU)
        k = max(-2.0, min(2.0, (d - radius) / radius))
        dx, dy = tx - k * rx / d, ty - k * ry / d
        want = math.atan2(dx, dy)  # NED course
        ff = math.atan(self.v ** 2 / (G * radius)) if d < 2 * radius else 0.0
        return max(-lim, min(lim, ff + 1.2 * wrap_pi(want - self.course_rad())))

    def step(self, t_s: float, dt_s: float) -> None:
        self.t_s = t_s
        self.phi += (self.nav_roll() - self.phi) * min(dt_s / self.cfg.roll_tau_s, 1.0)
        pitch_forced = self.mode == GUIDED and self._fresh(self.forced_pitch)
        target_v = (self.cfg.airspeed_min_mps if pitch_forced
                    else self.speed_target or self.params["AIRSPEED_CRUISE"])
        self._speed_step(target_v, dt_s)
        self.psi -= self.cfg.turn_efficiency * G * math.tan(self.phi) / self.v * dt_s
        self.psi = wrap_pi(self.psi)
        vx, vy = self.ground_velocity()
        self.px += vx * dt_s
        self.py += vy * dt_s
        self.climb = max(-3.0, min(3.0, (self.alt_target_m - self.alt_m) / 5.0))
        self.alt_m += self.climb * dt_s
        self.wind.step(dt_s)
        end_s = t_s + dt_s
        if end_s >= self._gps_next_s:  # a GPS fix of the position at end_s
            p = self.cfg
            late = p.gps_latency_s + float(self._gps_rng.uniform(0.0, p.gps_jitter_s))
            self._gps.append((end_s + late, end_s, self.px, self.py))
            self._gps_next_s = max(self._gps_next_s + 1.0 / p.gps_hz, end_s)
            del self._gps[:-16]

    def indicated_airspeed(self) -> float:
        return self.v - self.bias_mps

    def _speed_step(self, target_v: float, dt_s: float) -> None:
        """The TECS-like airspeed loop (module docstring), one explicit Euler step."""
        e = target_v - self.indicated_airspeed()
        drag = 0.15 * G * (1.0 / math.cos(self.phi) - 1.0)
        self.v += (e / SPEED_TAU_S + self.throttle_i - drag) * dt_s
        i = self.throttle_i + e / (SPEED_TAU_S * self.cfg.tecs_time_const_s) * dt_s
        self.throttle_i = max(-THROTTLE_I_MAX, min(THROTTLE_I_MAX, i))

    def reported_position(self, t_s: float) -> tuple[float, float]:
        """The EKF's position at ``t_s`` [ENU m]: the newest fix that has arrived, carried
        forward with the current ground velocity; the true position before any has."""
        arrived = [f for f in self._gps if f[0] <= t_s]
        if not arrived:
            return self.px, self.py
        _, t_fix, e, n = max(arrived, key=lambda f: f[1])
        vx, vy = self.ground_velocity()
        return e + vx * (t_s - t_fix), n + vy * (t_s - t_fix)

    # -- telemetry -----------------------------------------------------------------------------
    def due(self, t_s: float) -> list[tuple[int, mavlink.MAVLink_message]]:
        return [(COMPID, self.message(n, t_s)) for n in due(self.intervals_s, self._next_s, t_s)]

    def message(self, name: str, t_s: float) -> mavlink.MAVLink_message:
        ms = int(t_s * 1000) & 0xFFFFFFFF
        yaw = (math.pi / 2 - self.psi) % (2 * math.pi)
        vx, vy = self.ground_velocity()
        if name == "HEARTBEAT":
            base = R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (R.MAV_MODE_FLAG_SAFETY_ARMED
                                                         if self.armed else 0)
            if self.mode in LOITERING:
                base |= R.MAV_MODE_FLAG_GUIDED_ENABLED | R.MAV_MODE_FLAG_STABILIZE_ENABLED
            return R.MAVLink_heartbeat_message(
                R.MAV_TYPE_FIXED_WING, R.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode,
                R.MAV_STATE_ACTIVE if self.armed else R.MAV_STATE_STANDBY, 3)
        if name == "GLOBAL_POSITION_INT":
            lat, lon, alt = pymap3d.enu2geodetic(*self.reported_position(t_s), self.alt_m,
                                                 *self.home)
            return R.MAVLink_global_position_int_message(
                ms, round(float(lat) * 1e7), round(float(lon) * 1e7), round(float(alt) * 1000),
                round(self.alt_m * 1000), round(vy * 100), round(vx * 100),
                round(-self.climb * 100), round(math.degrees(yaw) * 100) % 36000)
        if name == "ATTITUDE":
            rate = -self.cfg.turn_efficiency * G * math.tan(self.phi) / self.v
            return R.MAVLink_attitude_message(ms, self.phi, 0.0, wrap_pi(yaw), 0.0, 0.0, -rate)
        if name == "VFR_HUD":
            return R.MAVLink_vfr_hud_message(self.indicated_airspeed(), math.hypot(vx, vy),
                                             round(math.degrees(yaw)) % 360, 55,
                                             self.home[2] + self.alt_m, self.climb)
        if name == "SYS_STATUS":
            return R.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0)
        raise ValueError(f"no telemetry message {name!r}")

    # -- from the GCS / agent ------------------------------------------------------------------
    def handle(self, msg, t_s: float) -> list[tuple[int, mavlink.MAVLink_message]]:
        self.t_s = t_s
        if getattr(msg, "target_system", self.sysid) not in (0, self.sysid):
            return []
        if getattr(msg, "target_component", COMPID) not in (0, COMPID):
            return []
        fn = self._handlers.get(msg.get_type())
        return fn(msg) if fn else []

    def _ack(self, msg, result: int) -> list:
        return [(COMPID, R.MAVLink_command_ack_message(msg.command, result, 0, 0,
                                                       msg.get_srcSystem(),
                                                       msg.get_srcComponent()))]

    def _text(self, text: str, severity: int = R.MAV_SEVERITY_WARNING) -> tuple:
        return (COMPID, R.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    def _on_command(self, msg) -> list:
        c, is_int = msg.command, msg.get_type() == "COMMAND_INT"
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if c == R.MAV_CMD_DO_SET_MODE:
            ok = int(p[0]) & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and self.set_mode(int(p[1]))
            return self._ack(msg, R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED)
        if c == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._ack(msg, self._interval(int(p[0]), p[1]))
        if c in (R.MAV_CMD_GUIDED_CHANGE_HEADING, R.MAV_CMD_GUIDED_CHANGE_SPEED):
            if self.mode != GUIDED:
                return self._ack(msg, R.MAV_RESULT_FAILED)
            if c == R.MAV_CMD_GUIDED_CHANGE_HEADING:
                if int(p[0]) not in (0, 1):
                    return self._ack(msg, R.MAV_RESULT_DENIED)
                self.heading_target = (int(p[0]), wrap_pi(math.radians(p[1])), max(p[2], 0.0))
            else:
                if not self.params["AIRSPEED_MIN"] <= p[1] <= self.params["AIRSPEED_MAX"]:
                    return self._ack(msg, R.MAV_RESULT_FAILED)
                self.speed_target = float(p[1])
            self.commands_seen.append(str(c))
            return self._ack(msg, R.MAV_RESULT_ACCEPTED)
        if c == R.MAV_CMD_DO_REPOSITION:
            if not is_int:
                return self._ack(msg, R.MAV_RESULT_UNSUPPORTED)
            e, n, _ = pymap3d.geodetic2enu(msg.x / 1e7, msg.y / 1e7, self.home[2], *self.home)
            self.set_mode(GUIDED)
            self.loiter_centre = (float(e), float(n))
            return self._ack(msg, R.MAV_RESULT_ACCEPTED)
        if c == R.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(msg, p)
        return self._ack(msg, R.MAV_RESULT_UNSUPPORTED)

    def _arm(self, msg, p) -> list:
        if p[0] == 1.0:
            if self.armed:
                return self._ack(msg, R.MAV_RESULT_ACCEPTED)
            if self.t_s < self.cfg.boot_arming_delay_s:
                return [*self._ack(msg, R.MAV_RESULT_FAILED),
                        self._text("PreArm: Waiting for RC / AHRS", R.MAV_SEVERITY_CRITICAL)]
            self.armed = True
            return self._ack(msg, R.MAV_RESULT_ACCEPTED)
        if int(p[1]) != 21196:  # disarming a flying plane needs the force magic
            return [*self._ack(msg, R.MAV_RESULT_FAILED), self._text("Disarm refused: flying")]
        self.armed = False
        return self._ack(msg, R.MAV_RESULT_ACCEPTED)

    def _interval(self, msg_id: int, us: float) -> int:
        name = next((n for n, i in STREAMS.items() if i == msg_id), None)
        if name is None:
            return R.MAV_RESULT_DENIED
        if us == -1 or us == 0:  # 0: the default, which for these streams is off
            self.intervals_s[name] = None
        elif us > 0:
            self.intervals_s[name] = us / 1e6
            self._next_s[name] = self.t_s
        else:
            return R.MAV_RESULT_DENIED
        return R.MAV_RESULT_ACCEPTED

    def _on_set_mode(self, msg) -> list:
        if msg.base_mode & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.set_mode(int(msg.custom_mode))
        return []

    def _on_att(self, msg) -> list:
        """ArduPlane's reading of SET_ATTITUDE_TARGET (GUIDED only)."""
        if self.mode != GUIDED:
            return []
        w, x, y, z = msg.q
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        mask = (msg.type_mask ^ 0xFF) & 0b10000111
        if mask & 0b10000001 or mask == 0b10000000:
            self.forced_roll = (roll, self.t_s)
            self.max_forced_roll_deg = max(self.max_forced_roll_deg, abs(math.degrees(roll)))
        if mask & 0b10000010 or mask == 0b10000000:
            self.forced_pitch = (pitch, self.t_s)
        return []

    def _on_pos_target(self, msg) -> list:
        if self.mode == GUIDED and not msg.type_mask & R.POSITION_TARGET_TYPEMASK_Z_IGNORE:
            self.alt_target_m = float(msg.alt)  # relative frames only, as flown here
        return []

    def _param(self, k: int) -> tuple:
        names = list(self.params)
        return (COMPID, R.MAVLink_param_value_message(
            names[k].encode(), self.params[names[k]], R.MAV_PARAM_TYPE_REAL32, len(names), k))

    def _on_param_list(self, msg) -> list:
        return [self._param(k) for k in range(len(self.params))]

    def _on_param_read(self, msg) -> list:
        names = list(self.params)
        k = msg.param_index if msg.param_index >= 0 else (
            names.index(msg.param_id) if msg.param_id in names else None)
        return [] if k is None or k >= len(names) else [self._param(k)]

    def _on_param_set(self, msg) -> list:
        if msg.param_id not in self.params:
            return []
        value = float(msg.param_value)
        if math.isfinite(value) and value > 0:
            self.params[msg.param_id] = float(np.float32(value))
        return [self._param(list(self.params).index(msg.param_id))]

    def _on_timesync(self, msg) -> list:
        return timesync_reply(msg, self.t_s)
