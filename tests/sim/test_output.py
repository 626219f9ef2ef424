"""The CSV and summary of `fgcs simulate` are honest functions of the simulated run."""


import numpy as np
import pytest

from formation.config import load_config
from sim.output import CSV_COLUMNS, read_csv, write_csv
from sim.simulator import Simulation
from tests import CONFIGS


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    cfg = load_config(CONFIGS / "paper_sim_8.yaml")
    res = Simulation(cfg, 1).run(40.0, log_every=1)
    path = tmp_path_factory.mktemp("csv") / "run.csv"
    rows = write_csv(res, path)
    return cfg, res, read_csv(path), rows


def test_csv_has_the_documented_columns_and_rows(run):
    cfg, res, cols, rows = run
    assert tuple(cols) == CSV_COLUMNS
    assert rows == res.t_s.size * len(cfg.drones) == cols["t_s"].size
    assert set(cols["drone"].astype(int)) == set(cfg.ids)


def test_x_bar_is_the_moving_mean_of_x_over_one_period(run):
    cfg, _, cols, _ = run
    window = 2 * np.pi / cfg.gains.w_radps
    for drone in cfg.ids:
        m = cols["drone"] == drone
        t, x, xb = cols["t_s"][m], cols["x"][m], cols["x_bar"][m]
        for k in np.linspace(np.searchsorted(t, window + 0.5), t.size - 1, 12).astype(int):
            grid = np.linspace(t[k] - window, t[k], 100001)
            ref = np.trapezoid(np.interp(grid, t, x), grid) / window
            assert xb[k] == pytest.approx(ref, abs=1e-6)


def test_summary_convergence_and_gaps_recomputed_from_csv(tmp_path):
    cfg = load_config(CONFIGS / "default_8.yaml")
    res = Simulation(cfg, 2).run(80.0, log_every=1)
    write_csv(res, tmp_path / "d.csv")
    cols = read_csv(tmp_path / "d.csv")
    ids = cfg.ids
    n = len(ids)
    xb = cols["x_bar"].reshape(-1, n)
    t = cols["t_s"].reshape(-1, n)[:, 0]
    gaps = np.stack([np.abs(xb[:, ids.index(a)] - xb[:, ids.index(b)])
                     for a, b in cfg.graph.edges], axis=1).max(axis=1)
    last_bad = np.flatnonzero(gaps >= 1.0)[-1]
    assert res.summary["converged_below_1m_at_s"] == pytest.approx(t[last_bad + 1])
    assert res.summary["final_max_gap_m"] == pytest.approx(gaps[-1], abs=1e-8)  # 12 digits
    omega = cols["omega"].reshape(-1, n)
    assert res.summary["max_abs_omega_radps"] == pytest.approx(np.abs(omega[:-1]).max())
