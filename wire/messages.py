"""The formation dialect's messages as typed values with units, and their wire conversion.

The station, the airborne agents and the simulated drones all import this module. Ids:
vehicles are sysid = drone id (1..250), the formation agent is component ``AGENT_COMPID``; the
station is sysid ``STATION_SYSID`` by default.

Messages are built and read by field name, one spelling: a typed field is the wire field's name
(``target_system``, ``neighbor_sysid``), with its unit appended where the wire gives one as an
attribute (``x_bar`` [m] is ``x_bar_m``); ``WIRE`` lists those that differ.

Path parameters travel as float32 (``FORMATION_ASSIGNMENT.param``): about 1 mm at 10 km from
home, 1e-7 rad of heading. The meeting law's plan (``guidance.meeting``) travels as float32
too, its positions relative to the message's own x_bar (double), so they stay mm-exact however
far the drones have flown. A received assignment is validated whole before anything is applied;
``ValueError`` names the field at fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import ClassVar

from guidance.meeting import COLUMNS, POSITIONS, V_MIN
from guidance.pathset import EllipseSpec, LineSpec, PathSpec
from wire import formation_dialect as mavlink

STATION_SYSID = 255
STATION_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190, a ground station component
AGENT_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
MAX_NEIGHBOURS = 32
# A transit measured against sent_time_us outside this [s of the target's clock] is not
# believed: below, the station's reckoning of our clock is from before we rebooted (or it is
# another clock, Unix time from an older station); above, older than anything still in use
TRANSIT_S = (-2.0, 30.0)

LAWS = {"paper": mavlink.FORMATION_LAW_PAPER, "rearmost": mavlink.FORMATION_LAW_REARMOST,
        "meeting": mavlink.FORMATION_LAW_MEETING}
LAW_NAMES = {v: k for k, v in LAWS.items()}
RESULTS = {
    "accepted": mavlink.FORMATION_ASSIGNMENT_RESULT_ACCEPTED,
    "invalid": mavlink.FORMATION_ASSIGNMENT_RESULT_INVALID,
    "old_revision": mavlink.FORMATION_ASSIGNMENT_RESULT_OLD_REVISION,
}
RESULT_NAMES = {v: k for k, v in RESULTS.items()}


class Flags:
    WINDOW_FULL = mavlink.FORMATION_STATUS_FLAGS_WINDOW_FULL
    STALE_NEIGHBOUR = mavlink.FORMATION_STATUS_FLAGS_STALE_NEIGHBOR
    AMPLITUDE_CAPPED = mavlink.FORMATION_STATUS_FLAGS_AMPLITUDE_CAPPED
    OUTSIDE_OMEGA_B = mavlink.FORMATION_STATUS_FLAGS_OUTSIDE_OMEGA_B
    ENGAGED = mavlink.FORMATION_STATUS_FLAGS_ENGAGED
    ALL_STALE = mavlink.FORMATION_STATUS_FLAGS_ALL_STALE
    STOCK_AUTOPILOT = mavlink.FORMATION_STATUS_FLAGS_STOCK_AUTOPILOT
    IN_CONTROL = mavlink.FORMATION_STATUS_FLAGS_IN_CONTROL


@dataclass(frozen=True)
class FormationStatus:
    """FORMATION_STATUS: one drone's guidance state (drone to station)."""

    time_boot_ms: int
    revision: int
    x_m: float
    x_bar_m: float
    x_bar_dot_mps: float
    phi_m: float
    gamma_m: float
    amplitude_m: float
    e_m: float
    x_bar_dot_d_mps: float
    rear_m: float = math.nan
    rear_rate_mps: float = 0.0
    rear_age_s: float = 0.0
    rear_via: int = 0  # sysid the estimate was taken from, 0 = own x_bar
    law: str = "paper"
    flags: int = 0
    plan: tuple[float, ...] = ()  # meeting law: its COLUMNS estimates, positions absolute [m]
    plan_via: tuple[int, ...] = ()  # sysid each was taken from, 0 = own; () with no plan

    # field -> FORMATION_STATUS field where they differ (the wire's units are attributes)
    WIRE: ClassVar[dict[str, str]] = {
        "x_m": "x", "x_bar_m": "x_bar", "x_bar_dot_mps": "x_bar_dot", "phi_m": "phi",
        "gamma_m": "gamma", "amplitude_m": "amplitude", "e_m": "e",
        "x_bar_dot_d_mps": "x_bar_dot_d", "rear_m": "rear", "rear_rate_mps": "rear_rate",
        "rear_age_s": "rear_age"}

    def to_message(self) -> mavlink.MAVLink_formation_status_message:
        f = _wire(self)
        f["law"] = LAWS[self.law]
        f["plan"], f["plan_via"] = _plan_out(self.plan, self.plan_via, self.x_bar_m)
        return mavlink.MAVLink_formation_status_message(**f)

    @classmethod
    def from_message(cls, m) -> FormationStatus:
        if m.law not in LAW_NAMES:
            raise ValueError(f"FORMATION_STATUS.law: unknown law {m.law}")
        plan, via = _plan_in(m.plan, m.plan_via, m.x_bar)
        return cls(**{**_fields(cls, m), "law": LAW_NAMES[m.law], "plan": plan,
                      "plan_via": via})


@dataclass(frozen=True)
class NeighborState:
    """FORMATION_NEIGHBOR: neighbour ``neighbor_sysid``'s state for drone ``target_system``."""

    target_system: int
    neighbor_sysid: int
    revision: int
    measured_time_boot_ms: int
    held_ms: int
    x_bar_m: float
    x_bar_dot_mps: float
    rear_m: float = math.nan
    rear_rate_mps: float = 0.0
    rear_age_s: float = 0.0
    rear_via: int = 0
    target_component: int = AGENT_COMPID
    transit_ms: int = 0  # estimated time on the wire, neighbour -> station -> target
    sent_time_us: int = 0  # the target's clock at sending, as the station reckons it (0: unknown)
    plan: tuple[float, ...] = ()  # as FormationStatus.plan
    plan_via: tuple[int, ...] = ()

    WIRE: ClassVar[dict[str, str]] = {
        "x_bar_m": "x_bar", "x_bar_dot_mps": "x_bar_dot", "rear_m": "rear",
        "rear_rate_mps": "rear_rate", "rear_age_s": "rear_age"}

    @classmethod
    def relaying(cls, status: FormationStatus, target_system: int, neighbor_sysid: int,
                 held_ms: int, transit_ms: int = 0, sent_time_us: int = 0) -> NeighborState:
        """What the station relays to ``target_system`` of ``neighbor_sysid``'s status."""
        s = status
        return cls(target_system=target_system, neighbor_sysid=neighbor_sysid,
                   revision=s.revision, measured_time_boot_ms=s.time_boot_ms, held_ms=held_ms,
                   x_bar_m=s.x_bar_m, x_bar_dot_mps=s.x_bar_dot_mps, rear_m=s.rear_m,
                   rear_rate_mps=s.rear_rate_mps, rear_age_s=s.rear_age_s, rear_via=s.rear_via,
                   transit_ms=transit_ms, sent_time_us=sent_time_us, plan=s.plan,
                   plan_via=s.plan_via)

    def age_at_arrival_s(self, received_s: float) -> float:
        """Age of the value when it reached the target at ``received_s`` [s of the target's
        clock]: the hold plus its time in transit measured in the target's clock (``received_s``
        minus ``sent_time_us``), else plus the station's estimate ``transit_ms`` (a station that
        sends no stamp in our clock: 0, or Unix time from an older one; or one that is off by
        more than ``TRANSIT_S``). Never negative.

        Measured here, the transit holds whatever the value waited for on the way, the station's
        own loop and queues included, which a round-trip estimate leaves out (it takes the least
        round trip, the link's own latency). Its error is the station's error on the target's
        clock less its error on the neighbour's (``held_ms``): each misses that drone's least
        uplink latency, so it is exact for drones on alike links."""
        transit_s = received_s - self.sent_time_us / 1e6
        if not (self.sent_time_us > 0 and TRANSIT_S[0] <= transit_s <= TRANSIT_S[1]):
            transit_s = self.transit_ms / 1000.0
        return max(self.held_ms / 1000.0 + transit_s, 0.0)

    def to_message(self) -> mavlink.MAVLink_formation_neighbor_message:
        f = _wire(self)
        f["held_ms"], f["transit_ms"] = _u16(self.held_ms), _u16(self.transit_ms)
        f["plan"], f["plan_via"] = _plan_out(self.plan, self.plan_via, self.x_bar_m)
        return mavlink.MAVLink_formation_neighbor_message(**f)

    @classmethod
    def from_message(cls, m) -> NeighborState:
        plan, via = _plan_in(m.plan, m.plan_via, m.x_bar)
        return cls(**{**_fields(cls, m), "plan": plan, "plan_via": via})


def _wire(msg) -> dict:
    """A typed message's fields under their FORMATION_* names (``WIRE``, else the same)."""
    return {msg.WIRE.get(f.name, f.name): getattr(msg, f.name) for f in fields(msg)}


def _fields(cls, m) -> dict:
    """A received FORMATION_* message's fields under the typed message's names."""
    return {f.name: getattr(m, cls.WIRE.get(f.name, f.name)) for f in fields(cls)}


def _plan_out(plan, via, x_bar_m: float) -> tuple[list[float], list[int]]:
    """A plan's wire fields: positions relative to x_bar; zeros with no plan (MAVLink 2
    truncates trailing zeros, so the other laws' messages keep their length)."""
    if not plan:
        return [0.0] * COLUMNS, [0] * COLUMNS
    if len(plan) != COLUMNS or len(via) != COLUMNS:
        raise ValueError(f"plan: {COLUMNS} estimates and {COLUMNS} vias, got {len(plan)} and "
                         f"{len(via)}")
    return ([v - x_bar_m if k in POSITIONS else v for k, v in enumerate(plan)],
            [int(v) for v in via])


def _plan_in(plan, via, x_bar_m: float) -> tuple[tuple[float, ...], tuple[int, ...]]:
    """A received plan, positions absolute; () where there is none: a slowest top speed
    that is not > 0 (NaN, or the zeros of a sender whose dialect lacks the extension)."""
    if not plan[V_MIN] > 0:
        return (), ()
    return (tuple(float(v) + x_bar_m if k in POSITIONS else float(v)
                  for k, v in enumerate(plan)), tuple(int(v) for v in via))


def _u16(ms: int) -> int:
    return min(max(int(ms), 0), 65535)


def encode_path(path: PathSpec) -> tuple[int, list[float]]:
    """(FORMATION_PATH_TYPE, param[6]) of a path."""
    if isinstance(path, LineSpec):
        return mavlink.FORMATION_PATH_TYPE_LINE, [path.origin_x_m, path.origin_y_m,
                                                  path.heading_rad, 0.0, 0.0, 0.0]
    return mavlink.FORMATION_PATH_TYPE_ELLIPSE, [
        path.center_x_m, path.center_y_m, path.semi_x_m, path.semi_y_m, path.rotation_rad,
        float(path.direction)]


def decode_path(path_type: int, param) -> PathSpec:
    """The path of an assignment; ``ValueError`` names the bad field."""
    p = [float(v) for v in param]
    bad = [k for k, v in enumerate(p) if not math.isfinite(v)]
    if bad:
        raise ValueError(f"FORMATION_ASSIGNMENT.param[{bad[0]}]: not a finite number")
    if path_type == mavlink.FORMATION_PATH_TYPE_LINE:
        return LineSpec(p[0], p[1], p[2])
    if path_type == mavlink.FORMATION_PATH_TYPE_ELLIPSE:
        for k in (2, 3):
            if not p[k] > 0:
                raise ValueError(f"FORMATION_ASSIGNMENT.param[{k}]: semi-axis must be > 0 m,"
                                 f" got {p[k]}")
        if p[5] not in (1.0, -1.0):
            raise ValueError(f"FORMATION_ASSIGNMENT.param[5]: direction must be +1 or -1, "
                             f"got {p[5]}")
        return EllipseSpec(p[0], p[1], p[2], p[3], p[4], int(p[5]))
    raise ValueError(f"FORMATION_ASSIGNMENT.path_type: unknown path type {path_type}")


@dataclass(frozen=True)
class Assignment:
    """FORMATION_ASSIGNMENT: a drone's path and neighbour set for one config revision."""

    target_system: int
    revision: int
    path: PathSpec
    neighbours: tuple[int, ...]
    target_component: int = AGENT_COMPID

    def __post_init__(self) -> None:
        if len(self.neighbours) > MAX_NEIGHBOURS:
            raise ValueError(f"neighbours: {len(self.neighbours)} exceeds {MAX_NEIGHBOURS}")
        for k, n in enumerate(self.neighbours):
            if not 1 <= n <= 250 or n == self.target_system:
                raise ValueError(f"neighbours[{k}]: {n} is not another drone's sysid (1..250)")
        if len(set(self.neighbours)) != len(self.neighbours):
            raise ValueError("neighbours: listed twice")

    def to_message(self) -> mavlink.MAVLink_formation_assignment_message:
        kind, param = encode_path(self.path)
        ids = list(self.neighbours) + [0] * (MAX_NEIGHBOURS - len(self.neighbours))
        return mavlink.MAVLink_formation_assignment_message(
            target_system=self.target_system, target_component=self.target_component,
            revision=self.revision, path_type=kind, param=param,
            neighbor_count=len(self.neighbours), neighbors=ids)

    @classmethod
    def from_message(cls, m) -> Assignment:
        if m.neighbor_count > MAX_NEIGHBOURS:
            raise ValueError(f"FORMATION_ASSIGNMENT.neighbor_count: {m.neighbor_count} exceeds "
                             f"{MAX_NEIGHBOURS}")
        path = decode_path(m.path_type, m.param)
        return cls(target_system=m.target_system, revision=m.revision, path=path,
                   neighbours=tuple(m.neighbors[: m.neighbor_count]),
                   target_component=m.target_component)


@dataclass(frozen=True)
class AssignmentAck:
    """FORMATION_ASSIGNMENT_ACK: a drone's answer for one revision."""

    target_system: int
    revision: int
    result: str  # accepted | invalid | old_revision
    target_component: int = STATION_COMPID

    def to_message(self) -> mavlink.MAVLink_formation_assignment_ack_message:
        return mavlink.MAVLink_formation_assignment_ack_message(
            target_system=self.target_system, target_component=self.target_component,
            revision=self.revision, result=RESULTS[self.result])

    @classmethod
    def from_message(cls, m) -> AssignmentAck:
        if m.result not in RESULT_NAMES:
            raise ValueError(f"FORMATION_ASSIGNMENT_ACK.result: unknown result {m.result}")
        return cls(target_system=m.target_system, revision=m.revision,
                   result=RESULT_NAMES[m.result], target_component=m.target_component)
