"""The typed contract of ``/api`` and ``/ws``: what the dashboard and any client may rely on.

The station core builds its state as plain data (``gcs.core.snapshot``); these models validate
it on the way out (a field the core adds or drops without the contract fails the API tests,
``extra="forbid"``), give ``/docs`` its response schemas, and write NaN and infinities as
JSON ``null``. Units are in the names; times name their clock (``*_age_s``: station monotonic
seconds since; ``t_unix_s``: Unix time; ``time_boot_ms``: the drone's boot clock).
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Literal

from pydantic import BaseModel, ConfigDict, create_model, field_validator

from wire.messages import FormationStatus


class Contract(BaseModel):
    model_config = ConfigDict(extra="forbid", ser_json_inf_nan="null")


class LinkState(Contract):
    name: str
    up: bool
    error: str | None
    signed: bool
    forward: bool
    peers: int
    frames_in: int
    bytes_in: int
    frames_out: int
    bytes_out: int
    loss_pct: float
    bad_frames: int
    unknown_ids: int
    refused_signature: int  # unsigned, forged or replayed, in all
    refused_by_cause: dict[str, int]  # bad_signature, replayed, too_old (signed links)
    over_budget: int
    send_errors: int
    rate_in_hz: float
    rate_out_hz: float
    budget_Bps: float | None  # noqa: N815 - bytes per second, the unit's own case
    faults_dropped: int


# The drone's last FORMATION_STATUS, field for field ``wire.messages.FormationStatus`` (one
# source: the typed message; NaN, e.g. ``rear_m`` under the paper law, is written as null).
_STATUS = typing.get_type_hints(FormationStatus)
StatusState = create_model(
    "StatusState", __base__=Contract, __doc__="The drone's last FORMATION_STATUS.",
    **{f.name: (_STATUS[f.name], ...) for f in dataclasses.fields(FormationStatus)})


class GroundTrack(Contract):
    """The station's own estimate from GLOBAL_POSITION_INT alone (``gcs.core.monitor``)."""

    x_m: float | None
    phi_m: float | None
    x_bar_m: float | None


class HeartbeatState(Contract):
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    mode: str
    armed: bool
    autopilot_name: str


class Telemetry(Contract):
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None
    vn_mps: float | None = None
    ve_mps: float | None = None
    course_deg: float | None = None
    airspeed_mps: float | None = None
    groundspeed_mps: float | None = None
    roll_rad: float | None = None
    yaw_rad: float | None = None
    yawspeed_radps: float | None = None
    battery_v: float | None = None
    battery_pct: int | None = None
    sensors_unhealthy: int | None = None  # SYS_STATUS bits enabled but not healthy (0: none)
    gps_fix_type: int | None = None  # GPS_FIX_TYPE (3: 3D)
    satellites: int | None = None


class VehicleState(Contract):
    sysid: int
    in_config: bool
    lost: bool
    rejoins: int
    redundant: bool
    conflict: str | None
    link: str | None
    routes: list[str]
    heartbeat_age_s: float | None
    last_seen_age_s: float
    messages_in: int
    bytes_in: int
    messages_out: int
    rate_hz: float
    loss_pct: float
    clock_rate: float
    rtt_ms: float
    telemetry: Telemetry
    heartbeat: HeartbeatState | None
    status: StatusState | None
    stock: bool
    in_control: bool | None
    ground: GroundTrack | None

    @field_validator("heartbeat", mode="before")
    @classmethod
    def _no_heartbeat_yet(cls, value):
        return value or None  # the core's empty dict: nothing heard from the autopilot yet


class VehicleDetail(VehicleState):
    params: dict[str, float]  # PARAM_VALUEs heard from the drone's agent


class GroundStationState(Contract):
    """A peer that identified as a ground station (QGroundControl, MAVProxy): not a drone."""

    sysid: int
    compid: int
    link: str
    last_seen_age_s: float
    frames: int


class EdgeState(Contract):
    a: int
    b: int
    error_m: float | None


class Alert(Contract):
    kind: str
    severity: Literal["info", "warning", "error"]
    sysid: int | None
    text: str
    since_s: float  # station clock: when it was raised
    times: int  # raised this many times this session


class LiveState(Contract):
    """One ``/ws`` message: the fleet, the formation's state and what the views show."""

    links: list[LinkState]
    vehicles: list[VehicleState]
    ground_stations: list[GroundStationState]
    state: str
    max_gap_m: float | None
    relayed: int
    edges: list[EdgeState]
    t_unix_s: float
    flight_s: float  # the formation's time (gcs.core.history): the plots' axis
    revision: int | Literal["replay"]
    pending: list[int]
    replay: dict | None  # the player's state while a recording is shown
    alerts: list[Alert]
    config_name: str
    events: int
