"""Requests to vehicles that expect an answer: parameter sets and reads, assignments, commands.

Each request is sent on the vehicle's primary route and retried (``retries`` times, every
``timeout_s`` of wall time) until its answer arrives; the result says which: ``acked``,
``refused`` (with the vehicle's reason), ``timed_out`` or ``not_connected``, never a bare
"sent". Answers are matched as MAVLink defines them: PARAM_VALUE by (sysid, param name),
FORMATION_ASSIGNMENT_ACK by (sysid, revision), COMMAND_ACK by (sysid, command).

A refused PARAM_SET answers the value still in force (as ArduPilot does); the reason is the
STATUSTEXT the vehicle sent with it, if any.
"""

from __future__ import annotations

import asyncio
import struct
import time
from dataclasses import dataclass

from wire import formation_dialect as mavlink
from wire.messages import AGENT_COMPID, Assignment, AssignmentAck


@dataclass(frozen=True)
class Result:
    sysid: int
    what: str  # e.g. "FORM_SLOPE = 0.1", "assignment r3", "command 400"
    state: str  # acked | refused | timed_out | not_connected
    reason: str = ""
    value: float | None = None  # PARAM_VALUE answered, for parameters

    @property
    def ok(self) -> bool:
        return self.state == "acked"


def float32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


class Requests:
    def __init__(self, station) -> None:
        self.station = station
        self._waiting: dict[tuple, list[asyncio.Future]] = {}
        self._texts: dict[int, list[tuple[float, str]]] = {}  # sysid -> recent STATUSTEXTs

    # -- answers (called from the station's handlers) -----------------------------------------
    def answered(self, key: tuple, value) -> None:
        for fut in self._waiting.pop(key, []):
            if not fut.done():
                fut.set_result(value)

    def statustext(self, sysid: int, text: str, now_s: float) -> None:
        recent = [(t, s) for t, s in self._texts.get(sysid, []) if now_s - t < 2.0]
        self._texts[sysid] = [*recent, (now_s, text)][-20:]

    def _reason(self, sysid: int, since_s: float, about: str) -> str:
        texts = [s for t, s in self._texts.get(sysid, []) if t >= since_s and about in s]
        return texts[-1] if texts else ""

    # -- asking -------------------------------------------------------------------------------
    async def _ask(self, sysid: int, msg, key: tuple, timeout_s: float, retries: int):
        v = self.station.vehicles.get(sysid)
        if v is None or v.lost or not v.routes:
            return None, "not_connected"
        fut = asyncio.get_running_loop().create_future()
        self._waiting.setdefault(key, []).append(fut)
        try:
            for _ in range(retries + 1):
                route = v.primary(time.monotonic())
                route.link.send(msg, route.key)
                try:
                    return await asyncio.wait_for(asyncio.shield(fut), timeout_s), "answered"
                except TimeoutError:
                    continue
            return None, "timed_out"
        finally:
            waiting = self._waiting.get(key, [])
            if fut in waiting:
                waiting.remove(fut)
            if not waiting:
                self._waiting.pop(key, None)

    async def set_param(self, sysid: int, name: str, value: float, timeout_s: float = 1.0,
                        retries: int = 2) -> Result:
        what = f"{name} = {value:g}"
        since = time.monotonic()
        msg = mavlink.MAVLink_param_set_message(sysid, AGENT_COMPID, name.encode(), value,
                                                mavlink.MAV_PARAM_TYPE_REAL32)
        got, state = await self._ask(sysid, msg, ("param", sysid, name), timeout_s, retries)
        if got is None:
            return Result(sysid, what, state)
        if got == float32(value):
            return Result(sysid, what, "acked", value=got)
        await asyncio.sleep(0.05)  # the STATUSTEXT follows the PARAM_VALUE
        return Result(sysid, what, "refused", self._reason(sysid, since, name) or
                      f"the vehicle kept {got:g}", value=got)

    async def read_param(self, sysid: int, name: str, timeout_s: float = 1.0,
                         retries: int = 2) -> Result:
        msg = mavlink.MAVLink_param_request_read_message(sysid, AGENT_COMPID, name.encode(), -1)
        got, state = await self._ask(sysid, msg, ("param", sysid, name), timeout_s, retries)
        return Result(sysid, name, "acked" if got is not None else state, value=got)

    async def push_assignment(self, a: Assignment, timeout_s: float = 1.0,
                              retries: int = 2) -> Result:
        what = f"assignment r{a.revision}"
        got, state = await self._ask(a.target_system, a.to_message(),
                                     ("assignment", a.target_system, a.revision), timeout_s,
                                     retries)
        if got is None:
            return Result(a.target_system, what, state)
        ack: AssignmentAck = got
        return Result(a.target_system, what, "acked" if ack.result == "accepted" else "refused",
                      "" if ack.result == "accepted" else ack.result)

    async def command(self, sysid: int, command: int, params: tuple[float, ...] = (),
                      compid: int = 1, timeout_s: float = 1.0, retries: int = 2) -> Result:
        p = (list(params) + [0.0] * 7)[:7]
        what = f"command {command}"
        since = time.monotonic()
        msg = mavlink.MAVLink_command_long_message(sysid, compid, command, 0, *p)
        got, state = await self._ask(sysid, msg, ("command", sysid, command), timeout_s, retries)
        if got is None:
            return Result(sysid, what, state)
        ok = got == mavlink.MAV_RESULT_ACCEPTED
        if ok:
            return Result(sysid, what, "acked")
        name = mavlink.enums["MAV_RESULT"][got].name if got in mavlink.enums["MAV_RESULT"] \
            else str(got)
        await asyncio.sleep(0.05)  # a STATUSTEXT saying why may follow the ACK
        why = self._reason(sysid, since, "refused")
        return Result(sysid, what, "refused", f"{name}: {why}" if why else name)
