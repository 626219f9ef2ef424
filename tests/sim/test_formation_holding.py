"""Formation holding where real flights differ from the model: wind and airspeed mismatch.

Judged against each seed's physical bound (``sim.bounds``, measured on the plant). The
benchmark (``benchmarks/formation_holding.py``) flies seeds 0-9 of every scenario and law; the
suite flies the first five of the hardest.
"""


import numpy as np
import pytest

from formation.config import load_config, parse_config
from sim.batch import batch
from sim.bounds import convergence_bound
from sim.simulator import Simulation
from tests import CONFIGS

SEEDS = range(5)


def _judge(res):
    conv = res.converged_at()
    after = res.max_gap_m[res.gap_t_s > conv] if conv is not None else np.array([np.inf])
    return conv, float(np.sqrt(np.mean(after ** 2))), res


def _fly(cfg, seed):
    return _judge(Simulation(cfg, seed).run(log_every=10))


@pytest.fixture(scope="module")
def mismatch_flights():
    """The five seeds flown as one batch (``sim.batch``: each run's figures are a single
    run's, tests/sim/test_batch.py): 21 s here against 54 s for five flights."""
    cfg = load_config(CONFIGS / "wind_mismatch_8.yaml")
    return cfg, dict(zip(SEEDS, batch([(cfg, s) for s in SEEDS]).run_batch(), strict=True))


@pytest.mark.parametrize("seed", SEEDS)
def test_wind_and_airspeed_mismatch_converge_near_the_physical_bound(seed, mismatch_flights):
    cfg, flights = mismatch_flights
    bound = convergence_bound(cfg, seed)
    conv, rms, _ = _judge(flights[seed])
    assert conv is not None, f"seed {seed} never converged (bound {bound.time_s:.0f} s)"
    assert rms < 0.3, rms
    # within twice the physical bound (the 1.5x is met by 6 of seeds 0-9: README)
    assert conv < 2.0 * bound.time_s, (conv, bound.time_s)


def test_without_speed_adaptation_the_same_flight_keeps_the_mismatch_gap():
    data = load_config(CONFIGS / "wind_mismatch_8.yaml").model_dump(mode="json")
    data["gains"]["consensus"].update(speed_adapt_s=0.0, damping_s=0.0)
    data["sim"]["duration_s"] = 300.0
    conv, _, res = _fly(parse_config(data), 0)
    assert conv is None and res.final_gaps_m.max() > 3.0


def test_the_paper_flight_scenario_holds_abreast_with_the_product_law():
    # the published law keeps Delta v / slope = 4 m here (tests/sim/test_scenarios.py); the
    # issue's line is a steady gap < 0.5 m. Seeds 0-9 flown as one batch (~10 s)
    cfg = load_config(CONFIGS / "paper_flight_2_holding.yaml")
    for seed, res in enumerate(batch([(cfg, s) for s in range(10)]).run_batch()):
        steady = res.max_gap_m[res.gap_t_s > 200.0]  # shared gusts of 0.8 m/s keep it moving
        assert steady.mean() < 0.5, (seed, steady.mean())


def test_speed_adaptation_under_the_k_a_law_leaves_no_steady_gap():
    # the k_a law gets k_a^2 / 2 = 0.91 of the slow-down it asks: measured against the exact
    # average, the speed factor left 0.37 m between the paper flight's drones in still air
    data = load_config(CONFIGS / "paper_flight_2.yaml").model_dump(mode="json")
    data["gains"]["consensus"].update(law="rearmost", speed_adapt_s=10.0)
    data["sim"].update(duration_s=200.0, wind={"east_mps": 0.0, "north_mps": 0.0})
    res = Simulation(parse_config(data), 0).run(log_every=10)
    assert res.max_gap_m[res.gap_t_s > 150.0].max() < 0.05
