"""The formation agent's MAVLink component (compid 191): what a drone's agent answers,
whoever hosts it (a simulated drone, ``sim.vehicle``, or the stock-autopilot agent,
``airborne.stock.agent``).

FORMATION_NEIGHBOR (stored), FORMATION_ASSIGNMENT (applied whole or refused, acked),
PARAM_REQUEST_LIST / _READ / PARAM_SET of the FORM_* gains (a refusal answers the value still in
force plus a STATUSTEXT saying why, as ArduPilot does) and MAV_CMD_FORMATION_ENGAGE.
"""

from __future__ import annotations

from airborne.agent import FormationAgent
from wire import formation_dialect as mavlink
from wire.messages import AGENT_COMPID, Assignment, NeighborState


def for_agent(msg) -> bool:
    """Addressed to the agent's component (or to every component)."""
    return getattr(msg, "target_component", 0) in (0, AGENT_COMPID)


def agent_heartbeat() -> mavlink.MAVLink_heartbeat_message:
    """The formation component's own 1 Hz HEARTBEAT, so a stock GCS (QGroundControl,
    MAVProxy, MAVSDK) lists component 191 and its FORM_* parameters without being told."""
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
        mavlink.MAV_STATE_ACTIVE, 3)


class AgentComponent:
    HANDLES = ("FORMATION_NEIGHBOR", "FORMATION_ASSIGNMENT", "PARAM_REQUEST_LIST",
               "PARAM_REQUEST_READ", "PARAM_SET", "COMMAND_LONG")

    def __init__(self, agent: FormationAgent) -> None:
        self.agent = agent
        self._texts = 0  # STATUSTEXT ids
        self._handlers = {"FORMATION_NEIGHBOR": self._on_neighbour,
                          "FORMATION_ASSIGNMENT": self._on_assignment,
                          "PARAM_REQUEST_LIST": self._on_param_list,
                          "PARAM_REQUEST_READ": self._on_param_read,
                          "PARAM_SET": self._on_param_set, "COMMAND_LONG": self._on_engage}

    def handle(self, msg, t_s: float) -> list[tuple[int, mavlink.MAVLink_message]]:
        fn = self._handlers.get(msg.get_type())
        return fn(msg, t_s) if fn else []

    def _on_engage(self, msg, t_s):
        if msg.command != mavlink.MAV_CMD_FORMATION_ENGAGE or not for_agent(msg):
            return []
        ok = mavlink.MAV_RESULT_DENIED
        if msg.param1 in (0.0, 1.0):
            self.agent.engaged = msg.param1 == 1.0
            ok = mavlink.MAV_RESULT_ACCEPTED
        return [(AGENT_COMPID, mavlink.MAVLink_command_ack_message(
            msg.command, ok, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))]

    def _on_neighbour(self, msg, t_s):
        self.agent.on_neighbour(NeighborState.from_message(msg), t_s)
        return []

    def _on_assignment(self, msg, t_s):
        try:
            a = Assignment.from_message(msg)
        except ValueError:
            a = None
        if a is None:
            ack = mavlink.MAVLink_formation_assignment_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), msg.revision,
                mavlink.FORMATION_ASSIGNMENT_RESULT_INVALID)
        else:
            ack = self.agent.on_assignment(a, msg.get_srcSystem()).to_message()
            ack.target_component = msg.get_srcComponent()
        return [(AGENT_COMPID, ack)]

    def _param_value(self, index: int) -> tuple[int, mavlink.MAVLink_message]:
        table = self.agent.param_values()
        name, value = table[index]
        return (AGENT_COMPID, mavlink.MAVLink_param_value_message(
            name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32, len(table), index))

    def _on_param_list(self, msg, t_s):
        if not for_agent(msg):
            return []
        return [self._param_value(k) for k in range(len(self.agent.param_values()))]

    def _on_param_read(self, msg, t_s):
        if not for_agent(msg):
            return []
        names = [n for n, _ in self.agent.param_values()]
        k = msg.param_index if msg.param_index >= 0 else (
            names.index(msg.param_id) if msg.param_id in names else None)
        return [] if k is None or k >= len(names) else [self._param_value(k)]

    def _on_param_set(self, msg, t_s):
        """Apply, then answer PARAM_VALUE with the value now in force (unchanged when
        refused, plus a STATUSTEXT saying why), as ArduPilot does."""
        if not for_agent(msg):
            return []
        names = [n for n, _ in self.agent.param_values()]
        reason = (self.agent.set_param(msg.param_id, float(msg.param_value))
                  if msg.param_id in names else f"{msg.param_id}: no such parameter")
        out = [] if msg.param_id not in names else [self._param_value(names.index(msg.param_id))]
        if reason is not None:
            out += statustext(mavlink.MAV_SEVERITY_WARNING, f"refused {reason}", self.text_id())
        return out

    def text_id(self) -> int:
        self._texts = self._texts % 65535 + 1
        return self._texts


def statustext(severity: int, text: str, text_id: int) -> list[tuple[int, mavlink.MAVLink_message]]:
    """STATUSTEXT in 50-byte chunks (MAVLink 2 ``id`` / ``chunk_seq`` for long texts)."""
    raw = text.encode()[:50 * 20]
    chunks = [raw[k:k + 50] for k in range(0, len(raw), 50)] or [b""]
    single = len(raw) < 50
    if not single and len(raw) % 50 == 0:
        chunks.append(b"")  # the last chunk must carry a NUL
    return [(AGENT_COMPID, mavlink.MAVLink_statustext_message(
        severity, c, 0 if single else text_id, 0 if single else k)) for k, c in enumerate(chunks)]
