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


def _workers_of(pid: int, n: int, deadline_s: float = 120.0) -> list[int]:
    """The pids of ``pid``'s ``n`` spawned pool workers, once all are there."""
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        kids = []
        for d in filter(str.isdigit, os.listdir("/proc")):
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
                cmd = Path(f"/proc/{d}/cmdline").read_bytes()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid and b"spawn_main" in cmd:
                kids.append(int(d))
        if len(kids) == n:
            return kids
        time.sleep(0.02)
    raise AssertionError(f"{n} workers of {pid} never came")


def _stopped(spec: Path, out: Path, workers: int, stop, chunks: int = 0,
             deadline_s: float = 120.0) -> tuple[int, str, list[int]]:
    """``fgcs sweep`` in its own process group, stopped by ``stop(proc, worker_pids)`` once
    its pool's ``workers`` are up (none for 1) and ``chunks`` chunks are written; returns
    (exit status, stderr, worker pids). SIGINT as a terminal leaves it: a test run started in
    the background (`make test &`) ignores SIGINT, its children inherit that and the sweep
    ran to its end."""
    proc = subprocess.Popen([FGCS, "sweep", str(spec), "--out", str(out), "--workers",
                             str(workers), "--no-progress"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        kids = _workers_of(proc.pid, workers) if workers > 1 else []
        deadline = time.monotonic() + deadline_s
        while len(list((out / "chunks").glob("chunk-*.parquet"))) < chunks:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.02)
        stop(proc, kids)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.returncode, err, kids


def _ctrl_c(proc: subprocess.Popen, _) -> None:
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group


def _gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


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
    chunks = out / "chunks"
    code, err, _ = _stopped(spec, out, 1, lambda proc, _: proc.send_signal(signal.SIGINT),
                            chunks=2)
    assert code == 130, err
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


def test_ctrl_c_stops_two_workers_at_once_even_as_they_start(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group: the workers too, here while they
    still import. Two chunks of 20 runs x 20 000 s take minutes each; the sweep must stop
    without waiting for them, without a worker's traceback, and leave no worker behind."""
    spec = _spec(tmp_path, duration_s=20_000, seeds=20, chunk_runs=20)
    code, err, kids = _stopped(spec, tmp_path / "out", 2, _ctrl_c)
    assert code == 130, err
    assert "the same command resumes" in err and "Traceback" not in err, err
    assert not list((tmp_path / "out" / "chunks").glob("chunk-*.parquet"))
    assert all(_gone(k) for k in kids)


def test_ctrl_c_stops_two_workers_flying_long_chunks_without_waiting_for_them(tmp_path):
    """Three 40 s runs first, then three of 40 000 s (minutes each, a chunk apiece): Ctrl-C
    once the short ones are written reaches both workers mid-flight. The pool used to wait
    for the running chunks and the one queued behind them."""
    spec = _spec(tmp_path, duration_s=None, seeds=3,
                 grid={"sim.duration_s": [40, 40_000]})
    out = tmp_path / "out"
    code, err, kids = _stopped(spec, out, 2, _ctrl_c, chunks=3, deadline_s=180)
    assert code == 130, err
    assert "the same command resumes" in err and "Traceback" not in err, err
    assert len(list((out / "chunks").glob("chunk-*.parquet"))) == 3
    assert all(_gone(k) for k in kids)


def test_a_worker_killed_mid_sweep_is_a_clear_error_and_the_sweep_resumes(tmp_path):
    spec, out = _spec(tmp_path), tmp_path / "out"
    # SIGKILL to one worker, as the out-of-memory killer does
    code, err, kids = _stopped(spec, out, 2, lambda _, kids: os.kill(kids[0], signal.SIGKILL),
                               chunks=1)
    assert code == 1, err
    assert "error: a worker process died" in err and "Traceback" not in err, err
    assert "the same command resumes" in err
    done = sorted(p.name for p in (out / "chunks").glob("chunk-*.parquet"))
    assert 1 <= len(done) < 8 and all(_gone(k) for k in kids)
    r = _fgcs("sweep", str(spec), "--out", str(out), "--workers", "2", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert f"resuming cli: {len(done)} of 8 chunks done" in r.stdout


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
