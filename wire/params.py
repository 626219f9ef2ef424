"""Guidance gains as MAVLink parameters (PARAM_REQUEST_LIST/READ, PARAM_SET, PARAM_VALUE).

Names are at most 16 characters, so QGroundControl, MAVProxy or any parameter client lists
and sets them like an autopilot's. Every value travels as MAV_PARAM_TYPE_REAL32; choices are
numbered (``FORM_LAW`` 0 = paper, 1 = rearmost; ``FORM_AMPLAW`` 0 = k_a, 1 = exact) and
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
from guidance.formation import Gains

# name -> (Gains attribute, config path, units, description)
TABLE: dict[str, tuple[str, str, str, str]] = {
    "FORM_V": ("v", "v_mps", "m/s", "nominal airspeed v"),
    "FORM_W": ("w", "w_radps", "rad/s", "oscillation frequency w"),
    "FORM_KE": ("k_e", "k_e_per_s", "1/s", "field gain k_e"),
    "FORM_KN": ("k_n", "k_n_radps", "rad/s", "heading gain k_n"),
    "FORM_OMAX": ("omega_max", "omega_max_radps", "rad/s", "turn-rate clip (0: none)"),
    "FORM_AMPLAW": ("amplitude_law", "amplitude.law", "", "0 k_a law, 1 exact inverse"),
    "FORM_KA": ("k_a", "amplitude.k_a", "", "amplitude gain k_A"),
    "FORM_AMAX": ("a_max", "amplitude.a_max_m", "m", "amplitude cap (0: 0.97 v/w)"),
    "FORM_WF": ("w_f", "amplitude.filter_radps", "rad/s", "amplitude filter frequency"),
    "FORM_LAW": ("consensus_law", "consensus.law", "", "0 paper, 1 rearmost"),
    "FORM_SLOPE": ("slope", "consensus.slope_mps_per_m", "1/s", "d x_bar_dot_d / d e"),
    "FORM_KI": ("k_i", "consensus.k_i_mps_per_m_s", "1/s^2", "integral gain"),
    "FORM_MAXAGE": ("max_age_s", "consensus.max_age_s", "s", "oldest rearmost estimate"),
    "FORM_WINDOW": ("window_periods", "consensus.window_periods", "", "x_bar window [T]"),
    "FORM_ADAPT": ("speed_adapt_s", "consensus.speed_adapt_s", "s",
                   "speed adaptation time constant (0: off)"),
    "FORM_DAMP": ("damping_s", "consensus.damping_s", "s", "gap-rate damping (adaptation)"),
}
STALE = "FORM_STALE"
NAMES = (*TABLE, STALE)
CHOICES = {"FORM_AMPLAW": ("k_a", "exact"), "FORM_LAW": ("paper", "rearmost")}
OPTIONAL = {"FORM_OMAX", "FORM_AMAX"}  # 0 on the wire means None


def to_config(g: Gains) -> GainsConfig:
    return GainsConfig.model_validate({
        "v_mps": g.v, "w_radps": g.w, "k_e_per_s": g.k_e, "k_n_radps": g.k_n,
        "omega_max_radps": g.omega_max,
        "amplitude": {"law": g.amplitude_law, "k_a": g.k_a, "a_max_m": g.a_max,
                      "filter_radps": g.w_f},
        "consensus": {"law": g.consensus_law, "slope_mps_per_m": g.slope,
                      "k_i_mps_per_m_s": g.k_i, "max_age_s": g.max_age_s,
                      "window_periods": g.window_periods,
                      "speed_adapt_s": g.speed_adapt_s, "damping_s": g.damping_s}})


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
