"""Formation config: shipped configs load; every invalid input is refused, naming its field."""

import json

import pytest
import yaml

from formation.config import ConfigError, FormationConfig, load_config, parse_config
from tests import CONFIGS


def _base():
    return {
        "drones": [{"id": 1, "path": {"type": "line", "origin_m": [0, 0]}},
                   {"id": 2, "path": {"type": "line", "origin_m": [0, 30]}},
                   {"id": 3, "path": {"type": "circle", "radius_m": 60}}],
        "graph": {"edges": [[1, 2], [2, 3]]},
        "gains": {"v_mps": 8.0},
    }


@pytest.mark.parametrize("name", sorted(p.name for p in CONFIGS.glob("*.yaml")))
def test_shipped_configs_load(name):
    cfg = load_config(CONFIGS / name)
    assert cfg.drones and cfg.gains.gains().v > 0


def test_expected_configs_are_shipped():
    names = {p.stem for p in CONFIGS.glob("*.yaml")}
    assert {"paper_sim_8", "paper_flight_2", "delta_3", "ellipses_3", "default_8"} <= names


def test_the_meeting_config_is_wind_mismatch_8_on_the_meeting_law():
    # one scenario, two laws: the README compares them, so nothing else may differ
    meeting = load_config(CONFIGS / "wind_mismatch_8_meeting.yaml").model_dump(mode="json")
    rearmost = load_config(CONFIGS / "wind_mismatch_8.yaml").model_dump(mode="json")
    assert (meeting["gains"]["consensus"]["law"], rearmost["gains"]["consensus"]["law"]) == \
        ("meeting", "rearmost")
    rearmost["gains"]["consensus"]["law"] = "meeting"
    for d in (meeting, rearmost):
        del d["name"], d["description"]
    assert meeting == rearmost


def test_paper_config_holds_the_authors_values():
    g = load_config(CONFIGS / "paper_sim_8.yaml")
    assert g.graph.edges == [(1, 2), (2, 3), (3, 4), (3, 5), (4, 6), (5, 7), (6, 8)]
    gains = g.gains.gains()
    assert (gains.v, gains.w, gains.k_a, gains.slope, gains.k_e, gains.k_n) == \
        (8.0, 0.6, 1.35, 0.07, 0.18, 1.0)
    assert gains.consensus_law == "paper" and gains.window_periods == 1.0
    assert gains.amplitude_cap == pytest.approx(0.97 * 8 / 0.6, abs=1e-3)
    assert g.sim.dt_s == 0.01 and g.sim.integrator == "euler"


def test_json_config_loads(tmp_path):
    p = tmp_path / "f.json"
    p.write_text(json.dumps(_base()))
    assert load_config(p).ids == [1, 2, 3]


def _problems(data):
    with pytest.raises(ConfigError) as exc:
        parse_config(data)
    return exc.value.problems, str(exc.value)


def _mutate(fn):
    d = _base()
    fn(d)
    return d


@pytest.mark.parametrize(("mutation", "path", "words"), [
    (lambda d: d.update(colour="red"), "colour", "Extra inputs"),
    (lambda d: d["gains"].update(v=8), "gains.v", "Extra inputs"),
    (lambda d: d["drones"][1].update(id=1), "drones[1].id", "duplicate drone id 1"),
    (lambda d: d["graph"]["edges"].append([3, 9]), "graph.edges[2]", "drone 9 is not in drones"),
    (lambda d: d["graph"].update(edges=[[1, 2]]), "graph.edges", "disconnected into [1, 2]; [3]"),
    (lambda d: d["gains"].update(amplitude={"k_a": 1.0}), "gains.amplitude.k_a", "greater than 1"),
    (lambda d: d["gains"].update(amplitude={"a_max_m": 14.0}), "gains.amplitude.a_max_m",
     "exceeds v/w = 13.333"),
    (lambda d: d["gains"].update(k_e_per_s=-0.1), "gains.k_e_per_s", "greater than 0"),
    (lambda d: d["gains"].update(consensus={"slope_mps_per_m": -1}),
     "gains.consensus.slope_mps_per_m", "greater than 0"),
    (lambda d: d["gains"].update(consensus={"k_i_mps_per_m_s": -1}),
     "gains.consensus.k_i_mps_per_m_s", "greater than or equal to 0"),
    (lambda d: d["drones"][0].update(id=251), "drones[0].id", "less than or equal to 250"),
    (lambda d: d["drones"][2]["path"].update(radius_m=0), "drones[2].path.radius_m",
     "greater than 0"),
    (lambda d: d["drones"][0].update(path={"type": "spiral"}), "drones[0].path", "spiral"),
    (lambda d: d["graph"]["edges"].append([2, 2]), "graph.edges[2]", "self-loop"),
    (lambda d: d["graph"]["edges"].append([2, 1]), "graph.edges[2]", "duplicate edge"),
    (lambda d: d.update(sim={"dt_s": 0}), "sim.dt_s", "greater than 0"),
    (lambda d: d.update(drones=[]), "drones", "at least 1 item"),
])
def test_invalid_config_names_the_field(mutation, path, words):
    problems, text = _problems(_mutate(mutation))
    assert any(p == path and words in m for p, m in problems), problems
    assert path in text


def test_cycles_are_accepted_with_a_warning():
    d = _base()
    d["graph"]["edges"].append([1, 3])
    with pytest.warns(UserWarning, match="cycles"):
        cfg = parse_config(d)
    assert len(cfg.graph.edges) == 3


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read file"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("drones: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid yaml"):
        load_config(bad)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ConfigError):
        load_config(empty)


def test_schema_is_json_and_forbids_extras():
    schema = FormationConfig.model_json_schema()
    assert schema["additionalProperties"] is False
    assert "drones" in schema["required"]
    json.dumps(schema)
    yaml.safe_dump(schema)


NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize(("mutation", "path", "words"), [
    (lambda d: d["gains"].update(v_mps=INF), "gains.v_mps", "finite number"),
    (lambda d: d["gains"].update(v_mps=1e308), "gains.v_mps", "less than or equal to 100"),
    (lambda d: d["gains"].update(consensus={"slope_mps_per_m": INF}),
     "gains.consensus.slope_mps_per_m", "finite number"),
    (lambda d: d["drones"][0]["path"].update(heading_rad=NAN), "drones[0].path.heading_rad",
     "finite number"),
    (lambda d: d["drones"][0]["path"].update(heading_rad=90.0), "drones[0].path.heading_rad",
     "less than or equal to 6.28"),  # degrees given where radians belong
    (lambda d: d["drones"][0]["path"].update(origin_m=[INF, 0.0]),
     "drones[0].path.origin_m[0]", "finite number"),
    (lambda d: d["drones"][0]["path"].update(origin_m=[1e308, 0.0]),
     "drones[0].path.origin_m[0]", "less than or equal to 1000000"),
    (lambda d: d["drones"][1].update(airspeed_offset_mps=NAN),
     "drones[1].airspeed_offset_mps", "finite number"),
    (lambda d: d["drones"][2]["path"].update(radius_m=-INF), "drones[2].path.radius_m",
     "finite number"),
    (lambda d: d.update(sim={"wind": {"east_mps": 1e9}}), "sim.wind.east_mps",
     "less than or equal to 30"),
    (lambda d: d.update(home={"alt_m": NAN}), "home.alt_m", "finite number"),
])
def test_every_number_is_finite_and_physical(mutation, path, words):
    problems, _ = _problems(_mutate(mutation))
    assert any(p == path and words in m for p, m in problems), problems


def test_yaml_inf_and_nan_are_refused_by_name():
    text = yaml.safe_dump(_base()).replace("v_mps: 8.0", "v_mps: .inf")
    assert ".inf" in text
    with pytest.raises(ConfigError, match=r"gains\.v_mps: .*finite number"):
        parse_config(yaml.safe_load(text))
