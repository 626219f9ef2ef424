"""A sweep spec: a base formation config and the axes to vary over it (``fgcs sweep``).

::

    name: slope_window_ki
    base: ../wind_mismatch_8.yaml      # a formation config, relative to this file
    duration_s: 400                    # optional: overrides the base's sim.duration_s
    seeds: 10                          # seeds 0..9, or a list [0, 3, 7]
    grid:                              # every combination of these (dotted config paths)
      gains.consensus.slope_mps_per_m: [0.04, 0.06, 0.08]
      gains.consensus.window_periods: [0.5, 1.0]
    random:                            # and/or `count` settings drawn with `seed`
      count: 20
      seed: 0
      axes:
        sim.wind.north_mps: {low: 0.0, high: 4.0}
        gains.amplitude.a_max_m: {low: 8.0, high: 13.0, log: true}
        gains.consensus.law: {choices: [paper, rearmost]}

Besides any field of the config (``gains.*``, ``sim.*``), three axes reshape the formation:
``drones`` (N parallel copies of the base's first path, spaced as its first two, the base's
airspeed offsets repeated), ``graph`` (``config``, ``chain``, ``star``, ``ring`` or
``random_tree``, drawn from the run's seed) and ``airspeed_offset_scale`` (each drone's
offset times this). Every run's config is validated before anything flies: a bad spec or a
value that makes a bad config is a ``ConfigError`` naming the field.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from formation.config import ConfigError, FormationConfig, load_config, parse_config

SHAPE_AXES = ("drones", "graph", "airspeed_offset_scale")
GRAPHS = ("config", "chain", "star", "ring", "random_tree")
MAX_RUNS = 1_000_000


class SpecError(ConfigError):
    """An invalid sweep spec (or a run of it that makes an invalid config): exit status 2,
    each problem as (field path in the spec, message)."""

    what = "sweep spec"


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class RandomAxis(Strict):
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: list[Any] | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> RandomAxis:
        if self.choices is not None:
            if not self.choices or self.low is not None or self.high is not None:
                raise ValueError("give either choices (non-empty) or low and high")
        elif self.low is None or self.high is None or not self.low <= self.high:
            raise ValueError("give low <= high (or choices)")
        elif self.log and self.low <= 0:
            raise ValueError("a log axis needs low > 0")
        return self

    def draw(self, rng: np.random.Generator) -> Any:
        if self.choices is not None:
            return self.choices[int(rng.integers(len(self.choices)))]
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))


class RandomAxes(Strict):
    count: Annotated[int, Field(ge=1, le=MAX_RUNS)]
    seed: int = 0
    axes: dict[str, RandomAxis] = Field(min_length=1)


class SweepSpec(Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")
    description: str = ""
    base: str
    duration_s: Annotated[float, Field(gt=0, le=1e5)] | None = None
    seeds: Annotated[int, Field(ge=1, le=10_000)] | list[int] = 1
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    random: RandomAxes | None = None
    chunk_runs: Annotated[int, Field(ge=1, le=10_000)] | None = Field(
        None, description="runs flown as one batch (default: as few equal chunks as keep "
        "every worker busy, each of at most 4 000 drones)")

    @model_validator(mode="after")
    def _axes(self) -> SweepSpec:
        for k, values in self.grid.items():
            if not values:
                raise ValueError(f"grid.{k}: needs at least one value")
        both = set(self.grid) & set(self.random.axes if self.random else ())
        if both:
            raise ValueError(f"grid: {sorted(both)} also drawn under random.axes")
        return self

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.seeds)) if isinstance(self.seeds, int) else list(self.seeds)

    @property
    def axes(self) -> list[str]:
        return list(self.grid) + list(self.random.axes if self.random else ())


class Run:
    """One flight of a sweep: its index, axis values, seed and validated config."""

    __slots__ = ("cfg", "index", "seed", "values")

    def __init__(self, index: int, values: dict[str, Any], seed: int,
                 cfg: FormationConfig) -> None:
        self.index, self.values, self.seed, self.cfg = index, values, seed, cfg


class Sweep:
    """A loaded spec: its base config and every run, validated."""

    def __init__(self, spec: SweepSpec, base: FormationConfig, source: str) -> None:
        self.spec, self.base, self.source = spec, base, source
        self.runs = self._expand()

    @property
    def digest(self) -> str:
        """Names this sweep's runs: a folder of results belongs to one digest."""
        data = {"spec": self.spec.model_dump(mode="json", exclude={"chunk_runs"}),
                "base": self.base.model_dump(mode="json")}
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]

    def settings(self) -> list[dict[str, Any]]:
        """The axis settings, in run order (the grid's product, then the random draws)."""
        spec = self.spec
        grid = [dict(zip(spec.grid, combo, strict=True))
                for combo in itertools.product(*spec.grid.values())] or [{}]
        if spec.random is None:
            return grid
        rng = np.random.default_rng(spec.random.seed)
        drawn = [{k: ax.draw(rng) for k, ax in spec.random.axes.items()}
                 for _ in range(spec.random.count)]
        return [{**g, **d} for g in grid for d in drawn]

    def _expand(self) -> list[Run]:
        settings = self.settings()
        seeds = self.spec.seed_list
        total = len(settings) * len(seeds)
        if total > MAX_RUNS:
            raise SpecError(self.source, [("grid", f"{total} runs; at most {MAX_RUNS}")])
        base = self.base.model_dump(mode="json")
        if self.spec.duration_s is not None:
            base["sim"]["duration_s"] = self.spec.duration_s
        runs, checked = [], {}
        for values in settings:
            key = json.dumps(values, sort_keys=True, default=str)
            for seed in seeds:
                shaped = "graph" in values and values["graph"] == "random_tree"
                ck = (key, seed if shaped else None)
                if ck not in checked:
                    checked[ck] = self._config(base, values, seed)
                runs.append(Run(len(runs), values, seed, checked[ck]))
        return runs

    def _config(self, base: dict, values: dict[str, Any], seed: int) -> FormationConfig:
        data = json.loads(json.dumps(base))
        problems = []
        # the formation's size first, then its graph, then the fields
        for path in sorted(values, key=lambda k: (k != "drones", k != "graph")):
            value = values[path]
            where = self._where(path)
            try:
                if path in SHAPE_AXES:
                    _reshape(data, path, value, seed)
                else:
                    _set(data, path, value)
            except (KeyError, TypeError, ValueError) as exc:
                problems.append((where, str(exc).strip("'\"")))
        if problems:
            raise SpecError(self.source, problems)
        try:
            return parse_config(data, f"{self.source} run {values}")
        except ConfigError as exc:
            out = []
            for field, msg in exc.problems:
                axis = _axis_of(field, values)
                if axis in values:
                    out.append((self._where(axis), f"{values[axis]!r} makes an invalid config: "
                                f"{field}: {msg}"))
                else:
                    out.append((f"with {values}" if values else "base", f"{field}: {msg}"))
            raise SpecError(self.source, out) from None

    def _where(self, axis: str) -> str:
        return (f"random.axes.{axis}" if self.spec.random and axis in self.spec.random.axes
                else f"grid.{axis}")


def _axis_of(field: str, values: dict[str, Any]) -> str:
    """The axis a config field's problem came from (the field itself otherwise)."""
    return next((k for k in values if field == k or field.startswith(k + ".")), field)


def _set(data: dict, path: str, value: Any) -> None:
    *parents, leaf = path.split(".")
    node = data
    for i, part in enumerate(parents):
        if not isinstance(node, dict) or part not in node or not isinstance(node[part], dict):
            raise KeyError(f"{'.'.join(parents[:i + 1])} is not a section of the config")
        node = node[part]
    if leaf not in node:
        raise KeyError(f"{path} is not a field of the config")
    node[leaf] = value


def _reshape(data: dict, axis: str, value: Any, seed: int) -> None:
    drones = data["drones"]
    if axis == "airspeed_offset_scale":
        for d in drones:
            d["airspeed_offset_mps"] = float(value) * d["airspeed_offset_mps"]
        return
    if axis == "drones":
        n = value
        if not isinstance(n, int) or not 1 <= n <= 250:
            raise ValueError(f"drones: {n!r} is not a whole number of drones in 1..250")
        first = drones[0]["path"]
        if first.get("type") != "line":
            raise ValueError("drones: the base's first path must be a line to be copied")
        o0 = first["origin_m"]
        o1 = drones[1]["path"]["origin_m"] if len(drones) > 1 else [o0[0], o0[1] + 20.0]
        step = (o1[0] - o0[0], o1[1] - o0[1])
        offsets = [d["airspeed_offset_mps"] for d in drones]
        data["drones"] = [{**drones[0], "id": k + 1, "initial": None,
                           "airspeed_offset_mps": offsets[k % len(offsets)],
                           "path": {**first, "origin_m": [o0[0] + k * step[0],
                                                          o0[1] + k * step[1]]}}
                          for k in range(n)]
        _reshape(data, "graph", "chain", seed)  # a graph axis, applied after, replaces it
        return
    if value not in GRAPHS:
        raise ValueError(f"graph: {value!r} is not one of {list(GRAPHS)}")
    ids = [d["id"] for d in data["drones"]]
    if value == "config":
        return
    pairs = list(itertools.pairwise(ids))
    if value == "star":
        pairs = [(ids[0], i) for i in ids[1:]]
    elif value == "ring" and len(ids) > 2:
        pairs.append((ids[-1], ids[0]))
    elif value == "random_tree":
        rng = np.random.default_rng(seed)
        pairs = [(ids[int(rng.integers(k))], ids[k]) for k in range(1, len(ids))]
    data["graph"] = {"edges": [list(p) for p in pairs]}


def load_sweep(path: str | Path) -> Sweep:
    """Read and expand a sweep spec; raises ``ConfigError`` naming the field at fault."""
    p = Path(path)
    try:
        raw = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise SpecError(str(p), [("", f"cannot read file: {exc.strerror}")]) from None
    except yaml.YAMLError as exc:
        raise SpecError(str(p), [("", f"not valid YAML: {exc}")]) from None
    try:
        spec = SweepSpec.model_validate(raw)
    except ValidationError as exc:
        raise SpecError(str(p), [(".".join(str(x) for x in e["loc"]) or "",
                                    e["msg"].removeprefix("Value error, "))
                                   for e in exc.errors()]) from None
    base_path = (p.parent / spec.base).resolve()
    try:
        base = load_config(base_path)
    except ConfigError as exc:
        raise SpecError(str(p), [("base", f"{spec.base}: {m}" if not f else
                                    f"{spec.base}: {f}: {m}") for f, m in exc.problems]) \
            from None
    return Sweep(spec, base, str(p))
