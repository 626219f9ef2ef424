"""The compiled kernels (sim.compiled) against the numpy reference they are compiled from.

Every flight here is flown twice or three times, from the same seed: with ``NUMPY`` (the
functions as written), with them compiled by numba, and with the fused compile a large batch
takes. The logs must be bit-equal: the compiler reads the same arithmetic in the same order
(no fastmath), so any difference is a kernel that compiles to something else.
"""

import contextlib
import ctypes
import signal
from pathlib import Path

import numpy as np
import pytest

from formation.config import load_config, parse_config
from guidance.graph import EdgeLayout, argmin_by_owner, min_by_owner, owner_argmin, owner_min
from guidance.kernels import NUMPY
from sim import compiled
from sim.batch import batch
from sim.simulator import Simulation
from tests import CONFIGS

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not installed")

# what each config exercises in the kernels: rearmost law + exact amplitude + RK4 (default_8);
# speed adaptation, gusts per run, airspeed offsets (wind_mismatch_8); the paper law, k_a
# amplitude, shared gusts (paper_flight_2); ellipses: curved paths (the Hessian branch)
FLIGHTS = [("default_8.yaml", 60.0), ("wind_mismatch_8.yaml", 60.0),
           ("paper_flight_2.yaml", 60.0), ("ellipses_3.yaml", 60.0)]


def _logs(cfg, seed: int, table, duration_s: float):
    return Simulation(cfg, seed, kernels=table).run(duration_s, log_every=5)


@pytest.mark.parametrize(("name", "duration_s"), FLIGHTS)
def test_a_compiled_flight_is_bit_equal_to_the_numpy_one(name, duration_s):
    cfg = load_config(CONFIGS / name)
    ref = _logs(cfg, 3, NUMPY, duration_s)
    for table in (compiled.compiled(), compiled.compiled(fused=True)):
        got = _logs(cfg, 3, table, duration_s)
        for field, values in ref.logs.items():
            assert np.array_equal(values, got.logs[field]), (table.name, field)
        assert got.summary == ref.summary


def test_integral_action_and_a_batch_with_per_drone_gains_compile_alike():
    """k_i > 0 runs the integral branch; three runs with different gains share one batch,
    so the per-drone gain arrays broadcast inside the kernels."""
    runs = []
    for k, (slope, k_i) in enumerate([(0.1, 0.0), (0.07, 0.002), (0.13, 0.01)]):
        data = load_config(CONFIGS / "default_8.yaml").model_dump(mode="json")
        data["gains"]["consensus"].update(slope_mps_per_m=slope, k_i_mps_per_m_s=k_i)
        runs.append((parse_config(data), k))
    ref = batch(runs, kernels=NUMPY).run_batch(80.0)
    got = batch(runs, kernels=compiled.compiled()).run_batch(80.0)
    assert [r.summary for r in got] == [r.summary for r in ref]
    assert all(np.array_equal(a.max_gap_m, b.max_gap_m) for a, b in zip(ref, got, strict=True))


def test_a_large_batch_takes_the_fused_table_and_matches_its_runs_alone():
    cfg = load_config(CONFIGS / "default_8.yaml")
    n_runs = -(-compiled.FUSE_DRONES // len(cfg.drones))  # just enough to be fused
    sim = batch([(cfg, s) for s in range(n_runs)])
    assert sim.kernels.name == "numba-fused"
    results = sim.run_batch(40.0)
    for seed in (0, n_runs - 1):
        alone = Simulation(cfg, seed)
        assert alone.kernels.name == "numba"
        assert results[seed].summary == alone.run(40.0).summary


def test_the_loop_twins_find_the_same_minima_as_the_numpy_helpers():
    rng = np.random.default_rng(4)
    for n, edges in [(6, [(0, 1), (1, 2), (2, 0), (3, 4)]),  # drone 5 has no entry
                     (40, [(int(rng.integers(0, i)), i) for i in range(1, 40)])]:
        lay = EdgeLayout(n, edges)
        arrays = (lay.owner, lay.starts, lay.with_neighbours, n)
        for _ in range(50):
            values = rng.integers(0, 4, lay.owner.size).astype(float)  # ties on purpose
            values[rng.random(values.size) < 0.2] = np.inf
            best, pick = owner_argmin(values, *arrays)
            for fn in (argmin_by_owner, compiled.jit(argmin_by_owner)):
                b, p = fn(values, *arrays)
                assert np.array_equal(b, best) and np.array_equal(p, pick)
            low = owner_min(values, *arrays)
            assert np.array_equal(compiled.jit(min_by_owner)(values, *arrays), low)


def test_the_table_follows_the_environment_and_the_size(monkeypatch):
    monkeypatch.setenv(compiled.ENV, "numpy")
    assert compiled.kernels(8) is NUMPY
    assert Simulation(load_config(CONFIGS / "default_8.yaml")).kernels is NUMPY
    monkeypatch.delenv(compiled.ENV)
    assert compiled.kernels(8).name == "numba"
    assert compiled.kernels(compiled.FUSE_DRONES).name == "numba-fused"


# Ctrl-C as it reaches compiled code: PyErr_SetInterrupt is what the C-level SIGINT handler
# does (async-signal-safe, no GIL needed), so the interrupt is pending when the kernel returns
_SIGINT = ctypes.pythonapi.PyErr_SetInterrupt
_SIGINT.restype, _SIGINT.argtypes = None, []


def _interrupted_pair(n):
    """A kernel that Ctrl-C reaches mid-call and that returns two arrays, as ``steer`` does."""
    _SIGINT()
    return np.zeros(n), np.ones(n)


@pytest.mark.filterwarnings("ignore:Cannot cache compiled function")
def test_ctrl_c_that_reaches_compiled_code_stays_a_keyboard_interrupt():
    """numba boxes each returned array with its type, unpickled by a Python callback; the
    pending SIGINT raises in the first and the second then returns with it set, which Python
    reports as a SystemError (the CI run of 2026-12-24: ``fgcs sweep`` stopped with Ctrl-C
    exited 1 with a traceback instead of 130 and its resume hint). Through either table's
    wrapper the stop must come out as the KeyboardInterrupt. Under Python's own SIGINT
    handler, as in a terminal: a run started in the background (``make test &``, CI) has
    SIGINT ignored, and PyErr_SetInterrupt then does nothing."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        for table in (compiled.compiled(), compiled.compiled(fused=True)):
            kernel = compiled.compiled_like(table, _interrupted_pair)
            with contextlib.suppress(KeyboardInterrupt):
                kernel(3)  # compiles; the callback's first call unpickles (not yet the failure)
            with pytest.raises(KeyboardInterrupt):
                kernel(3)
            with pytest.raises(SystemError):  # the failure itself, which the wrapper mends
                kernel.__wrapped__(3)
    finally:
        signal.signal(signal.SIGINT, before)


THREADS = """
import json, sys, threading
from formation.config import load_config
from sim.batch import batch
from sim.compiled import FUSE_DRONES
cfg = load_config(sys.argv[1])
n_runs = -(-FUSE_DRONES // len(cfg.drones))
out = {}
def fly(k):
    sim = batch([(cfg, s) for s in range(n_runs)])
    assert sim.kernels.name == "numba-fused"
    out[k] = [r.summary for r in sim.run_batch(5.0)]
threads = [threading.Thread(target=fly, args=(k,)) for k in range(2)]
[t.start() for t in threads]
[t.join() for t in threads]
print(json.dumps([out[0] == out[1], out[0][0]]))
"""


def test_two_threads_fly_fused_batches_side_by_side():
    """numba's workqueue layer terminates the process when two threads enter parallel code
    at once (a Dask worker with several threads); sim.compiled serialises fused calls."""
    import json
    import subprocess
    import sys

    cfg = CONFIGS / "default_8.yaml"
    proc = subprocess.run([sys.executable, "-c", THREADS, str(cfg)], capture_output=True,
                          text=True, timeout=600, cwd=CONFIGS.parent)
    assert proc.returncode == 0, proc.stderr[-2000:]
    same, first = json.loads(proc.stdout.strip().splitlines()[-1])
    assert same
    alone = Simulation(load_config(cfg), 0, kernels=NUMPY).run(5.0).summary
    assert json.loads(json.dumps(alone)) == first


def test_the_cache_of_other_sources_goes_once_stale_and_the_one_in_use_stays(tmp_path):
    """Every edit of guidance/ or sim/ names a new cache directory; the old ones are removed
    once unused for ``STALE_CACHE_S`` (a sibling used recently, e.g. by another checkout,
    stays)."""
    import os
    import subprocess
    import sys
    import time

    root = tmp_path / "formation-gcs" / "numba"
    stale, recent = root / "0123456789abcdef", root / "fedcba9876543210"
    for d in (stale, recent):
        (d / "guidance").mkdir(parents=True)
        (d / "guidance" / "kernel.nbi").write_bytes(b"old")
    old_s = time.time() - compiled.STALE_CACHE_S - 3600.0
    os.utime(stale, (old_s, old_s))
    code = "from sim.compiled import _cache_dir; print(_cache_dir())"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=CONFIGS.parent,
                          env={**os.environ, "XDG_CACHE_HOME": str(tmp_path)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    in_use = Path(proc.stdout.strip())
    assert in_use.parent == root and in_use.is_dir()
    assert not stale.exists()
    assert (recent / "guidance" / "kernel.nbi").read_bytes() == b"old"
