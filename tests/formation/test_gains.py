"""The one gain table names every gain of the config model, of the guidance and of FORM_*."""

import dataclasses

from pydantic import BaseModel

from formation.config import GainsConfig
from formation.gains import GAIN_TABLE, nested
from guidance.formation import Gains
from wire import params


def _leaves(model: type[BaseModel], prefix: str = "") -> set[str]:
    out = set()
    for name, field in model.model_fields.items():
        t = field.annotation
        if isinstance(t, type) and issubclass(t, BaseModel):
            out |= _leaves(t, f"{prefix}{name}.")
        else:
            out.add(prefix + name)
    return out


def test_the_table_names_every_config_gain_every_guidance_gain_once():
    assert {s.path for s in GAIN_TABLE} == _leaves(GainsConfig)
    assert {s.attr for s in GAIN_TABLE} == {f.name for f in dataclasses.fields(Gains)}
    assert len({s.param for s in GAIN_TABLE}) == len(GAIN_TABLE)
    assert all(len(s.param) <= 16 for s in GAIN_TABLE)  # MAVLink's param_id
    assert list(params.TABLE) == [s.param for s in GAIN_TABLE]


def test_config_gains_and_parameters_round_trip_through_the_table():
    cfg = GainsConfig.model_validate({
        "v_mps": 14.0, "w_radps": 0.5, "omega_max_radps": 0.4,
        "amplitude": {"law": "exact", "a_max_m": 20.0},
        "consensus": {"law": "rearmost", "slope_mps_per_m": 0.05, "speed_adapt_s": 10.0}})
    g = cfg.gains()
    assert (g.v, g.w, g.omega_max, g.amplitude_law, g.a_max, g.consensus_law, g.slope,
            g.speed_adapt_s) == (14.0, 0.5, 0.4, "exact", 20.0, "rearmost", 0.05, 10.0)
    assert params.to_config(g) == cfg
    assert GainsConfig.model_validate(nested(dataclasses.asdict(g))).gains() == g
