"""Sweep specs: expanded in a fixed order, every run's config validated before anything
flies, each problem named by its field in the spec."""

from pathlib import Path

import pytest
import yaml

from sim.sweep.spec import SpecError, load_sweep
from tests import CONFIGS


def _spec(tmp_path, **body) -> Path:
    data = {"name": "t", "base": str(CONFIGS / "default_8.yaml"), **body}
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_grid_times_draws_times_seeds_in_a_fixed_order(tmp_path):
    p = _spec(tmp_path, seeds=3, duration_s=50,
              grid={"gains.consensus.slope_mps_per_m": [0.1, 0.12],
                    "gains.consensus.window_periods": [0.5, 1.0]},
              random={"count": 4, "seed": 7, "axes": {
                  "sim.wind.north_mps": {"low": 0.0, "high": 3.0},
                  "gains.amplitude.a_max_m": {"low": 8.0, "high": 12.0, "log": True},
                  "gains.consensus.law": {"choices": ["paper", "rearmost"]}}})
    sw = load_sweep(p)
    assert len(sw.runs) == 2 * 2 * 4 * 3
    first, last = sw.runs[0], sw.runs[-1]
    assert first.values["gains.consensus.slope_mps_per_m"] == 0.1 and first.seed == 0
    assert last.values["gains.consensus.window_periods"] == 1.0 and last.seed == 2
    assert first.cfg.sim.duration_s == 50
    assert first.cfg.gains.consensus.slope_mps_per_m == 0.1
    assert first.cfg.sim.wind.north_mps == first.values["sim.wind.north_mps"]
    drawn = [r.values["gains.amplitude.a_max_m"] for r in sw.runs]
    assert all(8.0 <= a <= 12.0 for a in drawn) and len(set(drawn)) == 4
    # the same spec draws the same settings: a digest names them
    again = load_sweep(p)
    assert [r.values for r in again.runs] == [r.values for r in sw.runs]
    assert again.digest == sw.digest


def test_shape_axes_make_formations_of_their_own(tmp_path):
    p = _spec(tmp_path, seeds=[0, 5], grid={"drones": [3, 12],
                                            "graph": ["chain", "star", "random_tree"],
                                            "airspeed_offset_scale": [2.0]})
    sw = load_sweep(p)
    by = {(r.values["drones"], r.values["graph"], r.seed): r.cfg for r in sw.runs}
    star = by[(12, "star", 0)]
    assert len(star.drones) == 12 and len(star.graph.edges) == 11
    assert all(1 in e for e in star.graph.edges)
    assert by[(3, "chain", 0)].graph.edges == [(1, 2), (2, 3)]
    # a random tree per seed, a spanning tree each time
    t0, t5 = by[(12, "random_tree", 0)], by[(12, "random_tree", 5)]
    assert t0.graph.edges != t5.graph.edges and len(t0.graph.edges) == 11
    lines = [d.path.origin_m[1] for d in star.drones]
    assert lines[:3] == pytest.approx([0.0, 22.857, 45.714])


@pytest.mark.parametrize(("body", "field", "says"), [
    ({"grid": {"gains.consensus.slope_mps_per_m": [0.1, -0.2]}},
     "grid.gains.consensus.slope_mps_per_m", "-0.2 makes an invalid config"),
    ({"grid": {"gains.consensus.slop": [0.1]}}, "grid.gains.consensus.slop",
     "not a field of the config"),
    ({"grid": {"graph": ["mesh"]}}, "grid.graph", "'mesh' is not one of"),
    ({"random": {"count": 2, "axes": {"sim.wind.north_mps": {"low": 3, "high": 1}}}},
     "random.axes.sim.wind.north_mps", "low <= high"),
    ({"seeds": 0}, "seeds", "greater than or equal to 1"),
    ({"grid": {"gains.v_mps": []}}, "grid", "at least one value"),
    ({"base": "missing.yaml"}, "base", "cannot read file"),
    ({"colour": "red"}, "colour", "Extra inputs are not permitted"),
])
def test_a_bad_spec_names_its_field(tmp_path, body, field, says):
    with pytest.raises(SpecError) as err:
        load_sweep(_spec(tmp_path, **body))
    text = str(err.value)
    assert text.startswith(f"invalid sweep spec {tmp_path / 'spec.yaml'}")
    assert f"  {field}" in text and says in text, text
