"""Formation config: drones, paths, graph, gains, and the operating sections of
``formation.sections`` (simulation, station, stock autopilots), read from YAML or JSON.

Every model forbids unknown fields and carries units in its field names. ``load_config`` raises
``ConfigError`` whose message lists each problem as ``field.path: message``; nothing partial is
ever returned. The JSON Schema (``fgcs schema``) is ``FormationConfig.model_json_schema()``.
"""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import Field, ValidationError, model_validator

from formation.gains import GAIN_TABLE, at_path
from formation.sections import (
    XY,
    Angle,
    Gain,
    Home,
    Metres,
    Name,
    Seconds,
    SimConfig,
    Size,
    Speed,
    SpeedDelta,
    StationConfig,
    StockConfig,
    Strict,
    Text,
)
from guidance.consensus import needs_curve
from guidance.formation import Gains
from guidance.graph import components, has_cycle
from guidance.pathset import EllipseSpec, LineSpec, PathSpec


class LinePath(Strict):
    """Straight line through ``origin_m`` [east, north] with ``heading_rad`` from east, CCW."""

    type: Literal["line"]
    origin_m: XY = (0.0, 0.0)
    heading_rad: Angle = 0.0

    def spec(self) -> PathSpec:
        return LineSpec(self.origin_m[0], self.origin_m[1], self.heading_rad)


class EllipsePath(Strict):
    """Ellipse: ``semi_x_m`` along its rotated x axis, ``semi_y_m`` along y; travel ccw or cw."""

    type: Literal["ellipse"]
    center_m: XY = (0.0, 0.0)
    semi_x_m: Size
    semi_y_m: Size
    rotation_rad: Angle = 0.0
    direction: Literal["ccw", "cw"] = "ccw"

    def spec(self) -> PathSpec:
        return EllipseSpec(self.center_m[0], self.center_m[1], self.semi_x_m, self.semi_y_m,
                           self.rotation_rad, 1 if self.direction == "ccw" else -1)


class CirclePath(Strict):
    type: Literal["circle"]
    center_m: XY = (0.0, 0.0)
    radius_m: Size
    direction: Literal["ccw", "cw"] = "ccw"

    def spec(self) -> PathSpec:
        return EllipseSpec(self.center_m[0], self.center_m[1], self.radius_m, self.radius_m,
                           0.0, 1 if self.direction == "ccw" else -1)


Path_ = Annotated[LinePath | EllipsePath | CirclePath, Field(discriminator="type")]


class Pose(Strict):
    """Initial pose in local ENU: position [m] and heading [rad] from east, CCW."""

    x_m: Metres
    y_m: Metres
    heading_rad: Angle = 0.0


class Autopilot(Strict):
    """A stock autopilot (no formation code) flown by the formation agent (``airborne.stock``)."""

    kind: Literal["arduplane", "px4"] = "arduplane"
    url: Name | None = Field(None, description="where the agent reaches it: udpin:127.0.0.1:14600"
                            " (what SITL's --out sends to), tcp:127.0.0.1:5760, serial:/dev/"
                            "ttyACM0:115200; the simulated ArduPlane sends to a udpin's port or "
                            "listens on a tcp one, as SITL does")


class Drone(Strict):
    id: Annotated[int, Field(ge=1, le=250, description="MAVLink sysid")]
    path: Path_
    initial: Pose | None = None
    airspeed_offset_mps: SpeedDelta = 0.0
    autopilot: Autopilot | None = Field(None, description="a stock autopilot flown by the "
                                        "agent; None: the formation agent runs on board")


class Graph(Strict):
    edges: list[tuple[int, int]] = Field(default_factory=list, description="undirected, by id")


class AmplitudeGains(Strict):
    law: Literal["k_a", "exact"] = "k_a"
    k_a: Annotated[float, Field(gt=1, le=100, description="paper A_i gain (> 1)")] = 1.35
    a_max_m: Size | None = Field(None, description="amplitude cap (<= v/w); default 0.97 v/w")
    filter_radps: Gain = Field(2.0, description="amplitude filter natural frequency")


class ConsensusGains(Strict):
    law: Literal["paper", "rearmost", "meeting"] = Field(
        "paper", description="paper (the reference), rearmost (the product's), meeting (the "
        "bound's plan: simulated drones only, each drone's speed curve flown first)")
    slope_mps_per_m: Gain = Field(0.07, description="d x_bar_dot_d / d e")
    k_i_mps_per_m_s: float = Field(0.0, ge=0, le=100,
        description="integral gain (rearmost law)")
    max_age_s: Seconds = Field(5.0, description="oldest rearmost estimate accepted (rearmost law)")
    window_periods: Annotated[float, Field(gt=0, le=2)] = 1.0
    speed_adapt_s: float = Field(
        0.0, ge=0, le=600,
        description="rearmost law: time constant of each drone's speed factor (achieved "
        "over model average speed), which removes the gap airspeed offsets and wind leave; 0 off")
    damping_s: float = Field(
        0.0, ge=0, le=30,
        description="with speed adaptation: the gap's rate (own x_bar_dot minus the "
        "reference) times this is added to the gap, which damps the approach")
    horizon_s: float = Field(
        14.0, gt=0, le=600,
        description="meeting law: the plan's least time to meet, 1 / the slope once close")
    curve_s: float = Field(
        60.0, ge=0, le=3600,
        description="meeting law: speeds are asked through each drone's speed curve this long "
        "after the start, then through its speed factor")


class GainsConfig(Strict):
    v_mps: Speed
    w_radps: Gain = 0.6
    k_e_per_s: Gain = 0.18
    k_n_radps: Gain = 1.0
    omega_max_radps: Gain | None = None
    amplitude: AmplitudeGains = AmplitudeGains()
    consensus: ConsensusGains = ConsensusGains()

    @model_validator(mode="after")
    def _cap(self) -> GainsConfig:
        limit = self.v_mps / self.w_radps
        a = self.amplitude.a_max_m
        if a is not None and a > limit:
            raise ValueError(f"amplitude.a_max_m: {a} m exceeds v/w = {limit:.3f} m, an "
                             "oscillation no drone at this speed can fly")
        return self

    def gains(self) -> Gains:
        """The guidance's gains, through the one gain table (``formation.gains``)."""
        return Gains(**{s.attr: at_path(self, s.path) for s in GAIN_TABLE})


class FormationConfig(Strict):
    name: Name = "formation"
    description: Text = ""
    home: Home = Home()
    drones: Annotated[list[Drone], Field(min_length=1)]
    graph: Graph = Graph()
    gains: GainsConfig
    sim: SimConfig = SimConfig()
    station: StationConfig = StationConfig()
    stock: StockConfig = StockConfig()

    @model_validator(mode="after")
    def _topology(self) -> FormationConfig:
        ids = [d.id for d in self.drones]
        seen: set[int] = set()
        for k, i in enumerate(ids):
            if i in seen:
                raise ValueError(f"drones[{k}].id: duplicate drone id {i}")
            seen.add(i)
        index = {i: k for k, i in enumerate(ids)}
        pairs = set()
        for k, (a, b) in enumerate(self.graph.edges):
            for end in (a, b):
                if end not in index:
                    raise ValueError(f"graph.edges[{k}]: drone {end} is not in drones "
                                     f"(ids {sorted(ids)})")
            if a == b:
                raise ValueError(f"graph.edges[{k}]: self-loop on drone {a}")
            key = (min(a, b), max(a, b))
            if key in pairs:
                raise ValueError(f"graph.edges[{k}]: duplicate edge {a}-{b}")
            pairs.add(key)
        edges = self.edge_indices()
        labels = components(len(ids), edges)
        if len(set(labels.tolist())) > 1:
            groups: dict[int, list[int]] = {}
            for i, lab in zip(ids, labels.tolist(), strict=True):
                groups.setdefault(lab, []).append(i)
            parts = "; ".join(str(sorted(g)) for g in groups.values())
            raise ValueError(f"graph.edges: graph is disconnected into {parts}")
        if has_cycle(len(ids), edges):
            warnings.warn("graph.edges: the graph has cycles; the paper's proof assumes a tree "
                          "(Assumption 1), convergence is not guaranteed on closed paths",
                          stacklevel=2)
        return self

    def edge_indices(self) -> list[tuple[int, int]]:
        index = {d.id: k for k, d in enumerate(self.drones)}
        return [(index[a], index[b]) for a, b in self.graph.edges]

    @property
    def ids(self) -> list[int]:
        return [d.id for d in self.drones]


class ConfigError(ValueError):
    """An invalid formation config; ``problems`` is a list of (field path, message)."""

    what = "formation config"  # what was invalid, in the message's first line

    def __init__(self, source: str, problems: list[tuple[str, str]]) -> None:
        self.source, self.problems = source, problems
        lines = "\n".join(f"  {p}: {m}" if p else f"  {m}" for p, m in problems)
        super().__init__(f"invalid {self.what} {source}:\n{lines}")


_FIELD = re.compile(r"[a-z_][a-z0-9_]*(\[\d+\])?(\.[a-z_][a-z0-9_]*(\[\d+\])?)*")


def _loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in ("line", "ellipse", "circle", "function-after"):
            continue  # discriminated-union tags are not fields
        else:
            out += ("." if out else "") + str(part)
    return out


def relayable(cfg: FormationConfig, source: str, agent: bool = False) -> FormationConfig:
    """``cfg`` if its agents can fly it, else ``ConfigError``: a law that plans on speed
    curves (``guidance.consensus.CURVE_LAWS``) flies on simulated drones only, so it is
    refused for a config with a stock autopilot, and for a standalone agent (``agent``)."""
    refused = needs_curve(cfg.gains.consensus.law)
    stock = [k for k, d in enumerate(cfg.drones) if d.autopilot is not None]
    if refused and (agent or stock):
        where = "" if agent else f" (drones[{stock[0]}] flies a stock autopilot)"
        raise ConfigError(source, [("gains.consensus.law", refused + where)])
    return cfg


def parse_config(data: object, source: str = "<data>") -> FormationConfig:
    """Validate already-parsed data; raises ``ConfigError`` naming each bad field."""
    try:
        return FormationConfig.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            msg = err["msg"].removeprefix("Value error, ")
            path = _loc(err["loc"])
            head, sep, rest = msg.partition(": ")
            if sep and _FIELD.fullmatch(head):  # model-level checks name their own field
                path, msg = (f"{path}.{head}" if path else head), rest
            problems.append((path, msg))
        raise ConfigError(source, problems) from None


def load_config(path: str | Path) -> FormationConfig:
    """Read a YAML (.yaml/.yml) or JSON (.json) formation config file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(str(p), [("", f"cannot read file: {exc.strerror}")]) from None
    try:
        data = json.loads(text) if p.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(str(p), [("", f"not valid {p.suffix.lstrip('.') or 'YAML'}: {exc}")]) \
            from None
    return parse_config(data, str(p))
