r"""From the guidance's turn-rate command to what a stock autopilot obeys.

The guidance asks a course rate omega [rad/s] (ENU, CCW positive). A coordinated turn at
ground speed V needs bank :math:`\phi = \arctan(\omega V / (g\,\eta))` (NED roll, right wing
down positive, so a CCW turn is a negative roll), where eta is how much of the ideal
g tan(phi)/V the airframe actually turns (measured ~0.7 on an ArduPlane; ``TurnEfficiency``
estimates it in flight from measured roll and measured course rate, which closes the loop on
measured course).

Mappings (``stock.mapping``):

- ``attitude`` (ArduPlane GUIDED, PX4 offboard): SET_ATTITUDE_TARGET with that roll after a
  first-order lead for the autopilot's roll lag and the command's delay (``CommandDelay``).
  ArduPlane reads a roll-only target from the type_mask ``ROLL_ONLY_MASK`` (0b11000110: rates of
  pitch and yaw, throttle and attitude ignored, roll rate not): the attitude bit must stay set,
  or pitch and yaw are forced from ``q`` (to 0) and the plane slows to ~12 m/s. It must be
  re-sent within 3 s; the agent sends one per position fix (``stock.position_hz``).
- ``heading`` (ArduPlane GUIDED): MAV_CMD_GUIDED_CHANGE_HEADING to a *lead* course: measured
  course + wanted bank / GUIDED_P, so ArduPlane's P-only heading loop (bank = GUIDED_P x error)
  banks exactly as the turn needs. A plain target of the field's course lags ~3 s and cannot
  follow a 0.6 rad/s oscillation. Holds with no timeout, so the agent leaves GUIDED when it
  disengages (``Agent``).
"""

from __future__ import annotations

import math

from wire import formation_dialect as mavlink

G = 9.80665
ROLL_ONLY_MASK = 0b11000110
ARDUPLANE_GUIDED = mavlink.PLANE_MODE_GUIDED
ARDUPLANE_LOITER = mavlink.PLANE_MODE_LOITER
ARDUPLANE_MODES = {e.name.removeprefix("PLANE_MODE_"): m  # GUIDED: 15, LOITER: 12, ...
                   for m, e in mavlink.enums["PLANE_MODE"].items()
                   if m < mavlink.PLANE_MODE_ENUM_END}
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                  7: "STABILIZED", 8: "RATTITUDE"}


def mode_name(autopilot: int, custom_mode: int) -> str:
    """A HEARTBEAT's custom_mode as its autopilot names it."""
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return next((n for n, m in ARDUPLANE_MODES.items() if m == custom_mode),
                    f"mode {custom_mode}")
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        main = (custom_mode >> 16) & 0xFF
        return PX4_MAIN_MODES.get(main, f"main mode {main}")
    if autopilot == mavlink.MAV_AUTOPILOT_GENERIC:  # as pymavlink (MAVProxy) names a fixed
        return next((n for n, m in ARDUPLANE_MODES.items() if m == custom_mode),  # wing's
                    f"mode {custom_mode}")  # custom mode: ArduPlane's numbers
    return f"mode {custom_mode}"


def in_external_control_mode(autopilot: int, custom_mode: int) -> bool:
    """GUIDED on ArduPilot, OFFBOARD on PX4: the modes in which the agent may command."""
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return custom_mode == ARDUPLANE_GUIDED
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return (custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD
    return False


def wrap_pi(a: float) -> float:
    """An angle [rad] into [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def bank_for_turn(omega_radps: float, groundspeed_mps: float, efficiency: float,
                  max_bank_rad: float) -> float:
    """NED roll [rad] for course rate ``omega_radps`` (ENU, CCW +), clamped to the limit."""
    v = max(groundspeed_mps, 1.0)
    bank = -math.atan(omega_radps * v / (G * max(efficiency, 0.1)))
    return max(-max_bank_rad, min(max_bank_rad, bank))


def quaternion(roll: float, pitch: float = 0.0, yaw: float = 0.0) -> list[float]:
    """[w, x, y, z] of NED Euler angles (MAVLink's attitude quaternion)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def attitude_target(time_boot_ms: int, sysid: int, roll_rad: float, compid: int = 1,
                    px4_thrust: float | None = None, yaw_rad: float = 0.0):
    """SET_ATTITUDE_TARGET: ArduPlane roll-only, or (``px4_thrust``) PX4's full attitude with
    thrust (PX4 offboard takes the quaternion whole and needs a thrust)."""
    if px4_thrust is None:
        return mavlink.MAVLink_set_attitude_target_message(
            time_boot_ms, sysid, compid, ROLL_ONLY_MASK, quaternion(roll_rad), 0.0, 0.0, 0.0, 0.0)
    mask = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
            | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
    return mavlink.MAVLink_set_attitude_target_message(
        time_boot_ms, sysid, compid, mask, quaternion(roll_rad, 0.0, yaw_rad), 0.0, 0.0, 0.0,
        px4_thrust)


def lead_heading_deg(course_rad: float, bank_rad: float, guided_p_cd_per_rad: float) -> float:
    """The course target [deg, NED] whose error makes ArduPlane's heading loop bank
    ``bank_rad``: error = bank / GUIDED_P (GUIDED_P in centidegrees of bank per rad)."""
    p_rad_per_rad = math.radians(guided_p_cd_per_rad / 100.0)
    err = max(-math.pi * 0.9, min(math.pi * 0.9, bank_rad / p_rad_per_rad))
    return math.degrees(course_rad + err) % 360.0


def change_heading(sysid: int, course_deg: float, max_accel_mps2: float, compid: int = 1):
    return mavlink.MAVLink_command_long_message(
        sysid, compid, mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0.0, course_deg,
        max_accel_mps2, 0.0, 0.0, 0.0, 0.0)


class TurnEfficiency:
    """eta = measured course rate / (g tan(measured roll) / V), least squares with forgetting
    time ``tau_s``; 1.0 until the turns seen are large enough to tell (|rate| > 0.05 rad/s),
    then the last estimate that was (straight flight teaches nothing)."""

    def __init__(self, tau_s: float = 10.0, lo: float = 0.4, hi: float = 1.3) -> None:
        self.tau_s, self.lo, self.hi = tau_s, lo, hi
        self.sxy = self.sxx = 0.0
        self._held = 1.0

    def update(self, course_rate_radps: float, roll_rad: float, groundspeed_mps: float,
               dt_s: float) -> float:
        ideal = G * math.tan(roll_rad) / max(groundspeed_mps, 1.0)
        keep = math.exp(-dt_s / self.tau_s)
        self.sxy = keep * self.sxy + course_rate_radps * ideal * dt_s
        self.sxx = keep * self.sxx + ideal * ideal * dt_s
        return self.value

    @property
    def value(self) -> float:
        if self.sxx >= 0.05 ** 2 * self.tau_s * 0.2:  # enough turning to tell
            self._held = max(self.lo, min(self.hi, self.sxy / self.sxx))
        return self._held


class CommandDelay:
    """How long after a fix its roll target reaches the autopilot [s of the autopilot's clock]:
    the fix's age on arrival here plus the way back (the round trips' one-way latency). Both
    are in the autopilot's clock, so a wall-clock link's share grows with a SITL speedup (10 ms
    each way: 20 ms at 1x, 80 ms at 4x; unled, 4x closed 6 % faster than 1x). Smoothed over
    ~1 s of fixes at 20 Hz; a stall's longer delay is not led by more than ``max_s``."""

    def __init__(self, gain: float = 0.05, max_s: float = 0.5) -> None:
        self.gain, self.max_s = gain, max_s
        self.value = 0.0

    def update(self, fix_age_s: float, latency_s: float) -> float:
        delay_s = min(max(fix_age_s, 0.0) + latency_s, self.max_s)
        self.value += self.gain * (delay_s - self.value)
        return self.value
