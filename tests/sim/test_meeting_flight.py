"""The meeting law flown by the batch simulator on wind_mismatch_8: within the issue's 1.5x
of each seed's physical bound (``sim.bounds``), where the rearmost law needs up to 2x.

The five seeds of tests/sim/test_formation_holding.py, flown as one batch, each drone's speed
curve flown alone first (``sim.calibration``). The benchmark flies seeds 0-9
(``benchmarks/formation_holding.py``, README "Formation holding").
"""

import numpy as np
import pytest

from formation.config import load_config
from sim.batch import batch
from sim.bounds import convergence_bound
from sim.calibration import speed_curves
from sim.simulator import Simulation
from tests import CONFIGS

SEEDS = range(5)


def _meeting_config():
    return load_config(CONFIGS / "wind_mismatch_8_meeting.yaml")


@pytest.fixture(scope="module")
def flights():
    cfg = _meeting_config()
    return cfg, dict(zip(SEEDS, batch([(cfg, s) for s in SEEDS]).run_batch(), strict=True))


@pytest.mark.parametrize("seed", SEEDS)
def test_the_meeting_law_converges_within_one_and_a_half_bounds(seed, flights):
    cfg, res = flights
    bound = convergence_bound(cfg, seed)
    conv = res[seed].converged_at()
    assert conv is not None, f"seed {seed} never converged (bound {bound.time_s:.0f} s)"
    after = res[seed].max_gap_m[res[seed].gap_t_s > conv]
    assert conv < 1.5 * bound.time_s, (conv, bound.time_s)
    assert float(np.sqrt(np.mean(after ** 2))) < 0.3


def test_each_drones_curve_ends_at_the_bounds_own_speeds():
    # the calibration flies what sim.bounds flies at its two ends (v and the cap's speed)
    cfg = _meeting_config()
    model, achieved = speed_curves(lambda: Simulation(cfg, 3))
    bound = convergence_bound(cfg, 3)
    assert np.allclose(model[[0, -1]], [[cfg.gains.gains().floor], [8.0]])
    assert achieved[-1] == pytest.approx(bound.top_mps, abs=0.02)
    assert achieved[0] == pytest.approx(bound.at_cap_mps, abs=0.02)
    # non-decreasing in the model speed asked, to within the flights' noise
    assert np.all(np.diff(achieved, axis=0) > -0.05)


def test_a_config_and_seed_fly_their_calibration_legs_once_per_process(monkeypatch):
    # a swarm and the batch it is compared with (one config, one seed) calibrate alike: the
    # second is given the first's curves, which a law's edits do not reach, and another seed
    # flies its own legs
    monkeypatch.setattr("sim.calibration.CALIBRATION_S", 2.0)  # short legs: this is the memo
    monkeypatch.setattr("sim.simulator._CURVES", {})
    flown = []

    def counted(fresh, *args):
        flown.append(1)
        return speed_curves(fresh, *args)

    monkeypatch.setattr("sim.simulator.speed_curves", counted)
    cfg = _meeting_config()
    first, again, other = Simulation(cfg, 1), Simulation(cfg, 1), Simulation(cfg, 2)
    first.calibrate()
    first.guidance.law.curves[1][:] = 0.0  # the law's own array (set_curves makes it)
    with pytest.raises(ValueError):  # and the model speeds are a read-only view
        first.guidance.law.curves[0][:] = 0.0
    again.calibrate()
    assert len(flown) == 1 and again.guidance.law.curves[1].min() > 0
    fresh = speed_curves(lambda: Simulation(cfg, 1))
    assert np.array_equal(again.guidance.law.curves[1], np.maximum.accumulate(fresh[1]))
    other.calibrate()
    assert len(flown) == 2
