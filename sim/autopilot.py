"""What the simulated drone's autopilot (component 1) answers besides telemetry, so ground
stations that expect an autopilot (QGroundControl, MAVProxy, MAVSDK) get an honest answer at
once instead of timing out:

- the parameter protocol: a small set that describes this simulated airframe (``PARAMS``), all
  read-only: a PARAM_SET is answered with the value still in force and a STATUSTEXT saying so,
  as ArduPilot answers a refused set. A request to all components (target 0) is answered by
  both the autopilot and the formation component (191), each with its own count and indices;
- AUTOPILOT_VERSION on MAV_CMD_REQUEST_MESSAGE (148) or MAV_CMD_REQUEST_AUTOPILOT_
  CAPABILITIES: MAVLink 2 and float parameters, *no* FTP bit;
- MAVLink FTP: every request is NAKed (FileNotFound for opening or listing, UnknownCommand
  otherwise), so a client that tries FTP for the parameters falls back to PARAM_REQUEST_LIST
  at once.
"""

from __future__ import annotations

from wire import formation_dialect as mavlink

AUTOPILOT_COMPID = 1
CAPABILITIES = mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | \
    mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
FTP_NAK, FTP_OPEN_RO, FTP_LIST, FTP_OPEN_RW, FTP_CREATE = 129, 4, 3, 11, 6
FTP_FILE_NOT_FOUND, FTP_UNKNOWN_COMMAND = 10, 7


def for_autopilot(msg) -> bool:
    return getattr(msg, "target_component", 0) in (0, AUTOPILOT_COMPID)


class AutopilotComponent:
    """Component 1's parameters, version and FTP answers for one simulated drone."""

    def __init__(self, sysid: int, airspeed_mps: float, omega_limit_radps: float | None) -> None:
        self.params = {"SYSID_THISMAV": float(sysid),  # this drone's system id
                       "AIRSPEED_CRUISE": float(airspeed_mps),  # its true airspeed [m/s]
                       # the plant's turn-rate limit [rad/s] (0: none)
                       "SIM_OMEGA_MAX": float(omega_limit_radps or 0.0)}
        self._texts = 0

    def _value(self, index: int) -> tuple[int, mavlink.MAVLink_message]:
        name, value = list(self.params.items())[index]
        return (AUTOPILOT_COMPID, mavlink.MAVLink_param_value_message(
            name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32, len(self.params), index))

    def param_list(self, msg) -> list[tuple[int, mavlink.MAVLink_message]]:
        return [self._value(k) for k in range(len(self.params))] if for_autopilot(msg) else []

    def param_read(self, msg) -> list[tuple[int, mavlink.MAVLink_message]]:
        if not for_autopilot(msg):
            return []
        names = list(self.params)
        k = msg.param_index if msg.param_index >= 0 else (
            names.index(msg.param_id) if msg.param_id in names else None)
        return [] if k is None or k >= len(names) else [self._value(k)]

    def param_set(self, msg) -> list[tuple[int, mavlink.MAVLink_message]]:
        if not for_autopilot(msg):
            return []
        if msg.param_id not in self.params:
            if getattr(msg, "target_component", 0) == 0:
                return []  # the formation component's, perhaps: not ours to refuse
            return self._text(f"refused {msg.param_id}: no such parameter")
        why = f"refused {msg.param_id}: read-only on this simulated autopilot"
        return [self._value(list(self.params).index(msg.param_id)), *self._text(why)]

    def _text(self, text: str) -> list[tuple[int, mavlink.MAVLink_message]]:
        self._texts = self._texts % 65535 + 1
        return [(AUTOPILOT_COMPID, mavlink.MAVLink_statustext_message(
            mavlink.MAV_SEVERITY_WARNING, text.encode()[:50], self._texts, 0))]

    def version(self, sysid: int) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, sysid)

    def ftp(self, msg) -> list[tuple[int, mavlink.MAVLink_message]]:
        """A NAK for every FTP request (its sequence + 1, its session and opcode)."""
        if not for_autopilot(msg):
            return []
        req = bytes(msg.payload)
        seq = int.from_bytes(req[0:2], "little")
        opcode = req[3]
        error = FTP_FILE_NOT_FOUND if opcode in (FTP_OPEN_RO, FTP_LIST, FTP_OPEN_RW,
                                                 FTP_CREATE) else FTP_UNKNOWN_COMMAND
        nak = bytearray(251)
        nak[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        nak[2], nak[3], nak[4], nak[5] = req[2], FTP_NAK, 1, opcode
        nak[12] = error
        return [(AUTOPILOT_COMPID, mavlink.MAVLink_file_transfer_protocol_message(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(nak)))]
