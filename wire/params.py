"""Guidance gains as MAVLink parameters (PARAM_REQUEST_LIST/READ, PARAM_SET, PARAM_VALUE).

Names are at most 16 characters, so QGroundControl, MAVProxy or any parameter client lists
and sets them like an autopilot's. Every value travels as MAV_PARAM_TYPE_REAL32; choices are
numbered (``FORM_LAW`` 0 = paper, 1 = rearmost, 2 = meeting; ``FORM_AMPLAW`` 0 = k_a, 1 = exact) and
"automatic" is 0 (``FORM_AMAX`` 0 = 0.97 v/w, ``FORM_OMAX`` 0 = no clip).

A set is validated as the whole gain set would be in a config file (``formation.config``'s
pydantic model), so a value a config would refuse is refused here too, with the same reason.
``FORM_STALE`` is the agent's neighbour staleness limit, not a guidance gain.
"""

from __future__ import annotations

import dataclasses
import math

from pydantic import ValidationError

from formation.config import GainsConfig
from formation.gains import GAIN_TABLE, nested
from guidance.formation import Gains

# name -> (Gains attribute, config path, units, description), from the one gain table
TABLE: dict[str, tuple[str, str, str, str]] = {
    s.param: (s.attr, s.path, s.units, s.description) for s in GAIN_TABLE}
STALE = "FORM_STALE"
NAMES = (*TABLE, STALE)
CHOICES = {s.param: s.choices for s in GAIN_TABLE if s.choices}
OPTIONAL = {s.param for s in GAIN_TABLE if s.optional}  # 0 on the wire means None


def to_config(g: Gains) -> GainsConfig:
    return GainsConfig.model_validate(nested({s.attr: getattr(g, s.attr) for s in GAIN_TABLE}))


def values(g: Gains, stale_after_s: float) -> list[tuple[str, float]]:
    """Every parameter with its wire value, in index order."""
    out = []
    for name, (attr, *_rest) in TABLE.items():
        v = getattr(g, attr)
        if name in CHOICES:
            v = CHOICES[name].index(v)
        out.append((name, 0.0 if v is None else float(v)))
    out.append((STALE, float(stale_after_s)))
    return out


def apply(g: Gains, name: str, value: float) -> Gains:
    """The gains with ``name`` set to ``value``; ``ValueError`` says what is wrong."""
    if name not in TABLE:
        raise ValueError(f"{name}: no such parameter (known: {', '.join(NAMES)})")
    if not math.isfinite(value):
        raise ValueError(f"{name}: {value} is not a finite number")
    attr, path, _units, _ = TABLE[name]
    new: object = value
    if name in CHOICES:
        options = CHOICES[name]
        if value not in range(len(options)):
            raise ValueError(f"{name}: {value:g} is not one of " +
                             ", ".join(f"{k} ({o})" for k, o in enumerate(options)))
        new = options[int(value)]
    elif name in OPTIONAL and value == 0:
        new = None
    candidate = dataclasses.replace(g, **{attr: new})
    try:
        to_config(candidate)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ValueError(f"{name}: {err['msg'].removeprefix('Value error, ')} "
                         f"({path} = {value:g})") from None
    return candidate


def check_stale(value: float) -> float:
    if not (math.isfinite(value) and 0.2 <= value <= 30.0):
        raise ValueError(f"{STALE}: {value:g} s is outside 0.2..30 s")
    return float(value)
