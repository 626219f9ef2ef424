"""Formation edits on their own: what a diff names, and an order of parameter sets whose
every intermediate gain set a drone would accept."""


from formation.config import load_config, parse_config
from gcs.core.formation_ops import diff, neighbours_of, param_order
from tests import CONFIGS

CFG = load_config(CONFIGS / "delta_3.yaml")


def _variant(**changes):
    data = CFG.model_dump(mode="json")
    for path, value in changes.items():
        node, *keys = path.split("__")
        target = data[node]
        for k in keys[:-1]:
            target = target[k]
        target[keys[-1]] = value
    return parse_config(data, "test")


def test_a_diff_names_edges_paths_gains_and_sections_that_stay_on_the_ground():
    new = _variant(graph__edges=[[1, 2], [1, 3]], gains__consensus__slope_mps_per_m=0.05,
                   sim__duration_s=60.0)
    d = diff(CFG, new)
    assert d.edges_added == [(1, 3)] and d.edges_removed == [(2, 3)]
    assert d.gains == {"FORM_SLOPE": (0.1, 0.05)}
    assert d.other == ["sim"] and not d.home_moved and not d.empty
    assert diff(CFG, CFG).empty and diff(CFG, _variant(sim__duration_s=60.0)).empty


def test_parameters_are_ordered_so_every_step_is_a_valid_gain_set():
    # v 12 -> 8 with a cap of 18 m -> 12 m: v first would leave a cap above v/w (13.3 m)
    old = _variant(gains__v_mps=12.0, gains__amplitude__a_max_m=18.0).gains.gains()
    new = _variant(gains__v_mps=8.0, gains__amplitude__a_max_m=12.0).gains.gains()
    assert param_order(old, new) == [("FORM_AMAX", 12.0), ("FORM_V", 8.0)]
    assert param_order(new, old) == [("FORM_V", 12.0), ("FORM_AMAX", 18.0)]
    assert param_order(old, old) == []


def test_neighbours_come_from_the_edges_either_way():
    assert neighbours_of(CFG, 2) == (1, 3) and neighbours_of(CFG, 1) == (2,)
