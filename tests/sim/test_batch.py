"""Many formations in one simulation (sim.batch): each run's figures are exactly those of
the same config and seed flown alone, whatever else shares its arrays."""


import numpy as np
import pytest

from formation.config import load_config, parse_config
from sim.batch import BatchWind, batch
from sim.dynamics import Wind
from sim.simulator import Simulation
from tests import CONFIGS


def _variant(name: str, **changes) -> dict:
    data = load_config(CONFIGS / name).model_dump(mode="json")
    for path, value in changes.items():
        *parents, leaf = path.split("__")
        node = data
        for p in parents:
            node = node[p]
        node[leaf] = value
    return data


def test_a_batch_of_different_formations_flies_each_exactly_as_alone():
    base = "wind_mismatch_8.yaml"
    small = _variant("delta_3.yaml")
    small["gains"] = _variant(base)["gains"]  # same structure, another formation
    small["sim"] = {**_variant(base)["sim"], "seed": 0}
    runs = [
        (_variant(base), 0),
        (_variant(base, gains__consensus__slope_mps_per_m=0.09,
                  gains__consensus__k_i_mps_per_m_s=0.01, gains__amplitude__a_max_m=9.0), 1),
        (_variant(base, sim__wind__north_mps=1.0, sim__wind__gust_std_mps=0.6,
                  gains__v_mps=9.0, gains__k_e_per_s=0.25), 2),
        (_variant(base, sim__wind__gust_std_mps=0.4, sim__wind__gust_per_drone=True), 3),
        (small, 4),
    ]
    cfgs = [(parse_config(d), seed) for d, seed in runs]
    together = batch(cfgs).run_batch(60.0)
    for (cfg, seed), got in zip(cfgs, together, strict=True):
        alone = Simulation(cfg, seed).run(60.0)
        assert got.summary == alone.summary, seed
        assert np.array_equal(got.max_gap_m, alone.max_gap_m)
        assert got.capped_drone_s == alone.capped_drone_s
    # and they did fly differently: the runs are not one run five times
    assert len({r.summary["final_max_gap_m"] for r in together}) == len(runs)
    assert together[1].capped_drone_s > 0


def test_runs_of_another_structure_are_refused():
    a = parse_config(_variant("default_8.yaml"))
    b = parse_config(_variant("default_8.yaml", gains__consensus__window_periods=1.0))
    with pytest.raises(ValueError, match="share their structure"):
        batch([(a, 0), (b, 0)])


def test_gusts_drawn_ahead_are_the_draws_a_single_wind_makes():
    one = [Wind(k, 1.0, -2.0, 0.5, 3.0, np.random.default_rng(k), per_drone=k == 3)
           for k in (2, 3)]
    both = BatchWind([Wind(k, 1.0, -2.0, 0.5, 3.0, np.random.default_rng(k),
                           per_drone=k == 3) for k in (2, 3)])
    for _ in range(1200):  # across two of its blocks
        for w in one:
            w.step(0.01)
        both.step(0.01)
    assert np.array_equal(both.wx, np.concatenate([w.wx for w in one]))
    assert np.array_equal(both.wy, np.concatenate([w.wy for w in one]))
