"""What every config model shares, and the config's operating sections.

``Strict``, the base of every model: unknown fields are refused, values are frozen and finite.
The field types carry their unit and physical range (``Metres``, ``Speed`` ...). The sections
``sim:`` (the simulated plant: wind, airspeed spread, the simulated ArduPlane), ``home:``,
``station:`` and ``stock:`` say how a formation is flown rather than what it is; the formation
itself (drones, paths, graph, gains) is ``formation.config``, which assembles them all.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

# Every number is finite (``allow_inf_nan=False``) and within a physical range, so a typo, a
# degree given as radians or an outsider's 1e308 is refused by its field's name, never flown.
Metres = Annotated[float, Field(ge=-1e6, le=1e6)]  # a position: within 1 000 km of the origin
Size = Annotated[float, Field(gt=0, le=1e5)]  # a radius, semi-axis or distance [m]
Angle = Annotated[float, Field(ge=-2 * math.pi, le=2 * math.pi)]  # [rad]
Speed = Annotated[float, Field(gt=0, le=100)]  # an airspeed [m/s]
SpeedDelta = Annotated[float, Field(ge=-30, le=30)]  # an airspeed offset or wind [m/s]
Gain = Annotated[float, Field(gt=0, le=100)]  # a rate or gain [1/s, rad/s]
Altitude = Annotated[float, Field(ge=-1000, le=20000)]  # [m]
Seconds = Annotated[float, Field(gt=0, le=3600)]
XY = tuple[Metres, Metres]


def _utf8(text: str) -> str:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError("not text: a lone surrogate (e.g. \\ud800) cannot be stored or "
                         "shown") from None
    return text


Text = Annotated[str, AfterValidator(_utf8), Field(max_length=10_000)]
Name = Annotated[str, AfterValidator(_utf8), Field(max_length=200)]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Wind(Strict):
    east_mps: SpeedDelta = 0.0
    north_mps: SpeedDelta = 0.0
    gust_std_mps: Annotated[float, Field(ge=0, le=30)] = 0.0
    gust_tau_s: Seconds = 3.0
    gust_per_drone: bool = Field(False, description="independent gusts per drone (else shared)")


class InitialSpread(Strict):
    """Random initial poses in each path's frame, for drones without ``initial`` (seeded)."""

    along_m: XY = (0.0, 100.0)
    left_m: XY = (0.0, 20.0)
    heading_rad: tuple[Angle, Angle] = (-math.pi / 2, math.pi / 2)


class ArduPlaneSim(Strict):
    """The simulated ArduPlane (``sim.arduplane``): what differs from the ideal unicycle."""

    turn_efficiency: float = Field(
        0.7, gt=0, le=1.5,
        description="course rate / (g tan(bank) / V): 0.7 was measured on a real plane")
    roll_tau_s: float = Field(0.4, gt=0, le=10,
        description="first-order bank response")
    roll_limit_deg: Annotated[float, Field(gt=0, le=80)] = 45.0
    alt_m: Altitude = Field(100.0, description="cruise altitude above home")
    airspeed_min_mps: Speed = 12.0
    airspeed_max_mps: Speed = 32.0
    boot_arming_delay_s: float = Field(15.0, ge=0, le=3600,
        description="arming refused this long after boot")
    start_mode: Literal["FLY_BY_WIRE_A", "LOITER", "GUIDED", "AUTO"] = Field(
        "FLY_BY_WIRE_A", description="flying when the simulation starts (FBWA: wings level)")
    gps_hz: float = Field(
        5.0, gt=0, le=50,
        description="GPS fixes per second (a u-blox M8/M9 in a plane: 5-10)")
    gps_latency_s: float = Field(
        0.15, ge=0, le=1,
        description="a fix reaches the EKF this late (100-200 ms)")
    gps_jitter_s: float = Field(
        0.05, ge=0, le=0.5,
        description="plus up to this much, uniform")
    tecs_time_const_s: float = Field(
        5.0, gt=0, le=30,
        description="TECS_TIME_CONST: the airspeed loop's integrator regains, over about this "
                    "long, the speed a bank's load factor bleeds")


class SimConfig(Strict):
    dt_s: Annotated[float, Field(gt=0, le=1)] = 0.01
    duration_s: Annotated[float, Field(gt=0, le=1e6)] = 120.0
    seed: int = 0
    integrator: Literal["euler", "rk4"] = "euler"
    omega_limit_radps: Gain | None = Field(None, description="plant turn-rate limit")
    wind: Wind = Wind()
    airspeed_offset_std_mps: Annotated[float, Field(ge=0, le=10)] = 0.0
    initial: InitialSpread = InitialSpread()
    arduplane: ArduPlaneSim = ArduPlaneSim()


class Home(Strict):
    lat_deg: Annotated[float, Field(ge=-90, le=90)] = 37.1773
    lon_deg: Annotated[float, Field(ge=-180, le=180)] = -3.5986
    alt_m: Altitude = 720.0


class StationConfig(Strict):
    """How ``fgcs station`` runs this formation (command-line flags override it). Link URLs
    are checked by the station when it starts (``wire.urls``), with these field paths."""

    links: list[Name] = Field(["udpin:127.0.0.1:14550"],
                             description="link URLs with options, e.g. udpin:127.0.0.1:14550"
                             "?loss=0.1&delay_ms=200 or serial:/dev/ttyUSB0:57600")
    forwards: list[Name] = Field([], description="watch-only copies, e.g. udpout:127.0.0.1:14551")
    relay_hz: float = Field(5.0, gt=0, le=100,
        description="relay rate of each edge, in the drones' clock")
    lost_after_s: Seconds = Field(3.0, description="silence after which a drone is lost")
    sysid: Annotated[int, Field(ge=250, le=255)] = 255
    basemap: str | None = Field(
        None, description="a raster PMTiles v3 file drawn under the dashboard's map, relative "
        "to this config file (fgcs serve --basemap overrides it); none: a metric grid")


class StockConfig(Strict):
    """How the agent flies stock autopilots (``airborne.stock``): command mapping and safety."""

    mapping: Literal["attitude", "heading", "heading_field"] = Field(
        "attitude", description="attitude: roll targets (SET_ATTITUDE_TARGET); heading: lead "
        "course targets (MAV_CMD_GUIDED_CHANGE_HEADING); heading_field: the field's course as "
        "the target (lags ~3 s: kept to measure against)")
    position_hz: float = Field(
        20.0, ge=10, le=50,
        description="GLOBAL_POSITION_INT rate asked for; a command follows each fix")
    max_bank_deg: Annotated[float, Field(gt=0, le=70)] = 45.0
    alt_floor_m: Altitude = Field(40.0, description="below this (above home) the agent disengages")
    alt_ceiling_m: Altitude = Field(400.0, description="above this (above home) it disengages")
    fence_margin_m: Size = Field(150.0, description="farthest a drone may be from its own path")
    fence_radius_m: float = Field(5000.0, gt=0, le=1e6,
        description="farthest a drone may be from home")
    cruise_mps: Speed | None = Field(None, description="GUIDED_CHANGE_SPEED sent on engage "
                                   "(None: the autopilot keeps its own cruise)")
    telemetry_timeout_s: float = Field(1.0, gt=0, le=60,
        description="no position for this long: stop")
    fallback_mode: Literal["LOITER", "RTL", "CIRCLE"] | None = Field(
        "LOITER", description="set when the agent disengages while still in GUIDED (breach, "
        "lost telemetry, operator): clears GUIDED's targets; None leaves the mode")

    @model_validator(mode="after")
    def _alts(self) -> StockConfig:
        if not self.alt_floor_m < self.alt_ceiling_m:
            raise ValueError(f"alt_floor_m {self.alt_floor_m} must be below alt_ceiling_m "
                             f"{self.alt_ceiling_m}")
        return self
