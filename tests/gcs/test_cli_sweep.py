"""`fgcs sweep` as a user runs it: a dry run, a bad spec, a sweep stopped with Ctrl-C and
resumed without redoing its finished chunks, and its report."""

import os
import signal
import subprocess
import time
from pathlib import Path

import yaml

from sim.sweep.runner import read_rows, run_sweep, same_rows
from sim.sweep.spec import load_sweep
from tests import CONFIGS, FGCS


def _spec(tmp_path, **body) -> Path:
    data = {"name": "cli", "base": str(CONFIGS / "default_8.yaml"), "duration_s": 40,
            "seeds": 4, "chunk_runs": 1,
            "grid": {"gains.consensus.slope_mps_per_m": [0.08, 0.12]}, **body}
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _fgcs(*args, cwd=None):
    return subprocess.run([FGCS, *args], capture_output=True, text=True, timeout=300, cwd=cwd)


def test_dry_run_counts_and_estimates_without_flying(tmp_path):
    r = _fgcs("sweep", str(_spec(tmp_path)), "--dry-run", "--workers", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "cli: 8 runs (2 settings x 4 seeds) in 8 chunks" in r.stdout
    assert "estimated" in r.stdout and "on 2 local workers" in r.stdout
    assert not (tmp_path / "sweeps").exists()


def test_a_bad_spec_exits_2_naming_the_field_and_flies_nothing(tmp_path):
    spec = _spec(tmp_path, grid={"gains.consensus.slope_mps_per_m": [0.1, 0.0]})
    r = _fgcs("sweep", str(spec), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert "grid.gains.consensus.slope_mps_per_m: 0.0 makes an invalid config" in r.stderr
    assert not (tmp_path / "out").exists()
    r = _fgcs("sweep", str(_spec(tmp_path)), "--scheduler", "http://x")
    assert r.returncode == 2 and "--scheduler" in r.stderr


def test_a_stopped_sweep_resumes_without_redoing_finished_chunks(tmp_path):
    spec, out = _spec(tmp_path), tmp_path / "out"
    # Ctrl-C as an operator's terminal sends it: a test run started in the background (`make
    # test &`) ignores SIGINT, its children inherit that and the sweep ran to its end
    proc = subprocess.Popen([FGCS, "sweep", str(spec), "--out", str(out), "--workers", "1",
                             "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    chunks = out / "chunks"
    deadline = time.monotonic() + 120
    while len(list(chunks.glob("chunk-*.parquet"))) < 2:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "the same command resumes" in err
    done = {p.name: os.stat(p) for p in chunks.glob("chunk-*.parquet")}
    assert 2 <= len(done) < 8, "stopped before the end"

    r = _fgcs("sweep", str(spec), "--out", str(out), "--workers", "1", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert f"resuming cli: {len(done)} of 8 chunks done ({len(done)} runs)" in r.stdout
    for name, st in done.items():  # untouched: not flown again, not rewritten
        again = os.stat(chunks / name)
        assert (again.st_ino, again.st_mtime_ns) == (st.st_ino, st.st_mtime_ns), name
    fresh = run_sweep(load_sweep(spec), tmp_path / "fresh", progress=False, say=lambda s: None)
    assert same_rows(read_rows(out), read_rows(fresh.out))


def test_the_report_ranks_settings_and_draws_the_axes(tmp_path):
    spec = _spec(tmp_path, seeds=2, chunk_runs=None, duration_s=70,
                 grid={"gains.consensus.slope_mps_per_m": [0.04, 0.12],
                       "gains.consensus.window_periods": [0.5, 1.0]})
    out = tmp_path / "out"
    assert _fgcs("sweep", str(spec), "--out", str(out), "--no-progress").returncode == 0
    r = _fgcs("sweep", "report", str(out))
    assert r.returncode == 0, r.stderr
    page = (out / "report.html").read_text()
    assert page.count("<img src='data:image/png;base64,") == 3  # two axes, one pair
    rows = read_rows(out).to_pylist()
    axes = ("gains.consensus.slope_mps_per_m", "gains.consensus.window_periods")
    settings = {}
    for x in rows:
        settings.setdefault(tuple(x[a] for a in axes), []).append(
            x["converged_s"] if x["converged"] else 70.0)
    assert any(t < 70.0 for ts in settings.values() for t in ts), "something converged"
    # ranked by seeds converged, then the worst seed
    best = min(settings, key=lambda k: (-sum(t < 70.0 for t in settings[k]), max(settings[k])))
    first_row = page.split("<h2>Best settings</h2>")[1].split("<tr>")[2]
    assert first_row.startswith(f"<td>{best[0]:.4g}</td><td>{best[1]:.4g}</td>"), first_row
    r = _fgcs("sweep", "report", str(tmp_path))
    assert r.returncode == 1 and "not a sweep results folder" in r.stderr
