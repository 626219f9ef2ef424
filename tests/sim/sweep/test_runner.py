"""Flying a sweep: rows equal `fgcs simulate`'s figures, the same wherever the chunks ran
(one process, a local pool, a Dask LocalCluster standing for a real cluster)."""

import json
import math
from pathlib import Path

import pytest
import yaml

from gcs.cli import main
from sim.sweep.runner import MAX_AUTO_DRONES, plan_chunks, read_rows, run_sweep, same_rows
from sim.sweep.spec import load_sweep
from tests import CONFIGS


def _spec(tmp_path, **body) -> Path:
    data = {"name": "t", "base": str(CONFIGS / "default_8.yaml"), "duration_s": 60,
            "seeds": 2, **body}
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_each_row_is_what_fgcs_simulate_says_of_that_run(tmp_path, capsys):
    sw = load_sweep(_spec(tmp_path, grid={"gains.consensus.slope_mps_per_m": [0.05, 0.12],
                                          "sim.wind.north_mps": [0.0, 3.0]}))
    rows = read_rows(run_sweep(sw, tmp_path / "out", progress=False, say=lambda s: None).out)
    assert rows.num_rows == 8
    for row in rows.to_pylist()[::3]:
        run = sw.runs[row["run"]]
        cfg_path = tmp_path / f"run{run.index}.yaml"
        cfg_path.write_text(yaml.safe_dump(run.cfg.model_dump(mode="json")))
        capsys.readouterr()
        assert main(["simulate", str(cfg_path), "--seed", str(run.seed), "--json"]) == 0
        summary = json.loads(capsys.readouterr().out)
        conv = summary["converged_below_1m_at_s"]
        assert row["converged"] == (conv is not None)
        assert row["converged_s"] == conv or (conv is None and math.isnan(row["converged_s"]))
        for key in ("final_max_gap_m", "max_abs_omega_radps", "omega_saturated_s_per_drone"):
            assert row[key] == summary[key], key
    # the axes made a difference
    assert len({r["final_max_gap_m"] for r in rows.to_pylist()}) == 8


def test_a_local_pool_and_a_dask_cluster_write_identical_rows(tmp_path):
    distributed = pytest.importorskip("distributed")
    sw = load_sweep(_spec(tmp_path, seeds=3, grid={
        "gains.consensus.slope_mps_per_m": [0.08, 0.12],
        "gains.consensus.window_periods": [0.5, 1.0]}))
    quiet = {"progress": False, "say": lambda s: None}
    local = read_rows(run_sweep(sw, tmp_path / "local", workers=2, **quiet).out)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        remote = read_rows(run_sweep(sw, tmp_path / "dask", scheduler=cluster.scheduler_address,
                                     **quiet).out)
    assert local.num_rows == 12
    assert same_rows(local, remote)
    assert (tmp_path / "dask" / "sweep.json").read_text().count('"digest"') == 1


def test_a_folder_of_another_sweep_is_refused(tmp_path):
    from sim.sweep.runner import SweepError

    quiet = {"progress": False, "say": lambda s: None}
    run_sweep(load_sweep(_spec(tmp_path, duration_s=5)), tmp_path / "out", **quiet)
    other = load_sweep(_spec(tmp_path, duration_s=6))
    with pytest.raises(SweepError, match="holds another sweep"):
        run_sweep(other, tmp_path / "out", **quiet)


def test_the_runner_plans_few_large_equal_chunks_that_keep_every_worker_busy(tmp_path):
    """A batch steps faster the larger it is (up to a few thousand drones), so the runner's
    own plan is one chunk per worker per round, each within MAX_AUTO_DRONES."""
    def sizes(seeds, workers, **body):
        sw = load_sweep(_spec(tmp_path, seeds=seeds, **body))
        chunks = plan_chunks(sw, workers)
        assert sorted(i for c in chunks for i in c) == list(range(len(sw.runs)))
        return [len(c) for c in chunks]

    per_chunk = MAX_AUTO_DRONES // 8  # default_8's drones
    assert sizes(2 * per_chunk, 2) == [per_chunk, per_chunk]
    n = 2 * per_chunk + 2  # two rounds of two chunks, not a third chunk of two runs
    q = math.ceil(n / 4)
    assert sizes(n, 2) == [q, q, q, n - 3 * q]
    assert sizes(10, 2) == [5, 5]
    assert sizes(3, 8) == [1, 1, 1]
    assert sizes(10, 2, chunk_runs=3) == [3, 3, 3, 1]
    # structures that cannot share a batch are chunked apart, each for every worker
    assert sizes(4, 2, grid={"gains.consensus.window_periods": [0.5, 1.0]}) == [2, 2, 2, 2]
