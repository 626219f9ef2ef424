"""The one gain table: every guidance gain once, with its ``guidance.formation.Gains``
attribute, its place in a config's ``gains:`` section (``formation.config.GainsConfig``), its
MAVLink parameter (``FORM_*``, at most 16 characters: ``wire.params``), units and meaning.

``GainsConfig.gains()`` and the FORM_* parameters are derived from it; the config model keeps
the validation (ranges, the amplitude cap), and a test checks that its fields and this table
name the same gains.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GainSpec:
    param: str  # FORM_* parameter name
    attr: str  # guidance.formation.Gains attribute
    path: str  # dotted path under the config's gains:
    units: str
    description: str
    choices: tuple[str, ...] = ()  # numbered on the wire, in this order
    optional: bool = False  # None in the config (automatic, no clip) is 0 on the wire


GAIN_TABLE: tuple[GainSpec, ...] = (
    GainSpec("FORM_V", "v", "v_mps", "m/s", "nominal airspeed v"),
    GainSpec("FORM_W", "w", "w_radps", "rad/s", "oscillation frequency w"),
    GainSpec("FORM_KE", "k_e", "k_e_per_s", "1/s", "field gain k_e"),
    GainSpec("FORM_KN", "k_n", "k_n_radps", "rad/s", "heading gain k_n"),
    GainSpec("FORM_OMAX", "omega_max", "omega_max_radps", "rad/s", "turn-rate clip (0: none)",
             optional=True),
    GainSpec("FORM_AMPLAW", "amplitude_law", "amplitude.law", "", "0 k_a law, 1 exact inverse",
             choices=("k_a", "exact")),
    GainSpec("FORM_KA", "k_a", "amplitude.k_a", "", "amplitude gain k_A"),
    GainSpec("FORM_AMAX", "a_max", "amplitude.a_max_m", "m", "amplitude cap (0: 0.97 v/w)",
             optional=True),
    GainSpec("FORM_WF", "w_f", "amplitude.filter_radps", "rad/s", "amplitude filter frequency"),
    GainSpec("FORM_LAW", "consensus_law", "consensus.law", "", "0 paper, 1 rearmost, 2 meeting",
             choices=("paper", "rearmost", "meeting")),
    GainSpec("FORM_SLOPE", "slope", "consensus.slope_mps_per_m", "1/s", "d x_bar_dot_d / d e"),
    GainSpec("FORM_KI", "k_i", "consensus.k_i_mps_per_m_s", "1/s^2", "integral gain"),
    GainSpec("FORM_MAXAGE", "max_age_s", "consensus.max_age_s", "s", "oldest rearmost estimate"),
    GainSpec("FORM_WINDOW", "window_periods", "consensus.window_periods", "", "x_bar window [T]"),
    GainSpec("FORM_ADAPT", "speed_adapt_s", "consensus.speed_adapt_s", "s",
             "speed adaptation time constant (0: off)"),
    GainSpec("FORM_DAMP", "damping_s", "consensus.damping_s", "s",
             "gap-rate damping (adaptation)"),
    GainSpec("FORM_HORIZON", "horizon_s", "consensus.horizon_s", "s",
             "meeting law: least time to meet"),
    GainSpec("FORM_CURVE", "curve_s", "consensus.curve_s", "s",
             "meeting law: speed curve used this long"),
)
BY_PARAM = {s.param: s for s in GAIN_TABLE}


def nested(values: dict[str, object]) -> dict:
    """``{attr: value}`` as the nested ``gains:`` mapping of a config."""
    out: dict = {}
    for s in GAIN_TABLE:
        *parents, leaf = s.path.split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = values[s.attr]
    return out


def at_path(obj: object, path: str) -> object:
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj
