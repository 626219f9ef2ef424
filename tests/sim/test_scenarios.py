"""End to end: the paper's scenario behaves as the authors', the defaults converge faster."""


import numpy as np
import pytest

from formation.config import load_config
from guidance import amplitude as amp
from sim.batch import batch
from sim.simulator import Simulation
from tests import CONFIGS

SEEDS = range(10)


def _converge(name: str, duration_s: float):
    """Seeds 0-9 of one config flown as one batch (``sim.batch``; each run's figures are its
    single run's, tests/sim/test_batch.py): ~10 s here, where ten flights on a pool of two
    took 90 s. Per seed: the convergence time, the summary and the initial x_bar spread."""
    sim = batch([(load_config(CONFIGS / name), s) for s in SEEDS])
    x_bar0 = sim.paths.parameter(sim.plant.px, sim.plant.py, None)  # x_bar at t = 0 is x
    ends = np.append(sim.run_starts[1:], sim.paths.n)
    spreads = [float(np.ptp(x_bar0[a:b])) for a, b in zip(sim.run_starts, ends, strict=True)]
    results = sim.run_batch(duration_s, log_every=100)
    return [(r.converged_at(), r.summary, spread)
            for r, spread in zip(results, spreads, strict=True)]


@pytest.fixture(scope="module")
def runs():
    return {"paper": _converge("paper_sim_8.yaml", 400.0),
            "default": _converge("default_8.yaml", 120.0)}


def test_paper_law_takes_minutes_as_the_authors_saw(runs):
    times = [c for c, _, _ in runs["paper"]]
    done = [t for t in times if t is not None]
    # NOTES: gaps below 1 m only after 200-300 s, for some seeds not within 400 s
    assert all(t > 120.0 for t in done)  # the 120 s figure is never converged
    assert len(done) >= 5
    assert 150.0 <= float(np.median(done)) <= 350.0


def test_defaults_converge_within_120_s_for_every_seed(runs):
    times = [c for c, _, _ in runs["default"]]
    assert all(t is not None and t <= 120.0 for t in times), times
    for (paper, _, _), (default, _, _) in zip(runs["paper"], runs["default"], strict=True):
        assert paper is None or default < paper


def test_defaults_are_near_the_physical_bound(runs):
    # the fastest any law can close a gap D: D / (v - x_bar_dot(A_max)) (NOTES); the initial
    # x_bar spread is a lower bound on the largest gap to the rearmost
    cfg = load_config(CONFIGS / "default_8.yaml")
    g = cfg.gains.gains()
    rate = g.v - amp.average_velocity(g.amplitude_cap, g.v, g.w)
    for conv, summary, spread in runs["default"]:
        assert conv >= spread / rate * 0.9  # no law beats physics
        assert conv <= spread / rate + 3 * g.period_s
        assert summary["final_max_gap_m"] < 0.05


def test_delta_and_ellipse_formations_converge():
    for name in ("delta_3.yaml", "ellipses_3.yaml"):
        sim = Simulation(load_config(CONFIGS / name), 0)
        res = sim.run(log_every=100)
        assert res.converged_at() is not None, name
    # on the ellipses x keeps growing lap after lap (unwrapped arc length)
    assert res.logs["x"][-1].min() > sim.paths.period_m.max()


def test_flight_scenario_shows_the_published_laws_speed_mismatch_gap():
    # with airspeeds 16.1 and 15.9 m/s a pure slope law settles at dv / slope = 0.2/0.05 = 4 m
    res = Simulation(load_config(CONFIGS / "paper_flight_2.yaml"), 0).run(300.0, log_every=100)
    assert 2.0 < res.summary["final_max_gap_m"] < 6.0


def test_simulation_is_deterministic_from_seed():
    cfg = load_config(CONFIGS / "paper_flight_2.yaml")
    a = Simulation(cfg, 3).run(20.0, log_every=50).logs["x_m"]
    b = Simulation(cfg, 3).run(20.0, log_every=50).logs["x_m"]
    c = Simulation(cfg, 4).run(20.0, log_every=50).logs["x_m"]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_a_second_run_continues_the_same_clock():
    cfg = load_config(CONFIGS / "delta_3.yaml")
    whole = Simulation(cfg, 1).run(30.0, log_every=1)
    split = Simulation(cfg, 1)
    first = split.run(10.0, log_every=1)
    second = split.run(20.0, log_every=1)
    assert first.t_s[-1] == pytest.approx(10.0) and second.t_s[0] == pytest.approx(10.01)
    assert split.t_s == pytest.approx(30.01)
    for name in ("x_m", "x_bar", "amplitude", "omega"):
        joined = np.vstack([first.logs[name], second.logs[name]])
        assert np.array_equal(joined, whole.logs[name]), name
