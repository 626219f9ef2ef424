"""Fly a sweep: its runs in chunks (one batched simulation each, ``sim.batch``) on a local
process pool or a Dask distributed cluster, one Parquet file per finished chunk.

A results folder holds ``sweep.json`` (the spec, the base config, its digest and the chunk
plan) and ``chunks/chunk-NNNNN.parquet``, one row per run. A chunk's file is written whole
(to a temporary name, then renamed) by this process only, so workers need no shared disk; a
stopped sweep resumes with the chunks that have no file. Rows depend only on the spec (seeds,
axis values), never on where or in what order the chunks ran.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from contextlib import closing
from pathlib import Path
from typing import Any

import numpy as np

from formation.config import ConfigError, parse_config
from sim.batch import batch, structure_key
from sim.output import replacing
from sim.simulator import CONVERGED_GAP_M, Result
from sim.sweep.spec import Sweep

MAX_AUTO_DRONES = 4000  # drones of a chunk the runner plans itself
NEVER_WINDOW_S = 60.0  # residual of a run that never converged: over its last 60 s
METRICS = ("drones", "converged", "converged_s", "residual_rms_m", "residual_max_m",
           "final_max_gap_m", "cap_s_per_drone", "max_abs_omega_radps",
           "omega_saturated_s_per_drone")


class SweepError(RuntimeError):
    """A results folder that cannot take this sweep, a cluster that cannot be reached, or a
    local worker that died."""


def metrics(res: Result) -> dict[str, Any]:
    """One run's figures. "Converged" is ``fgcs simulate``'s (every neighbour gap below 1 m
    for good); the residual is the largest gap's RMS and max from then on (over the last
    60 s if it never converged); the cap time is each drone's time at the amplitude cap."""
    conv = res.converged_at(CONVERGED_GAP_M)
    after = res.gap_t_s >= (conv if conv is not None else res.gap_t_s[-1] - NEVER_WINDOW_S)
    tail = res.max_gap_m[after]
    n = len(res.ids)
    s = res.summary
    return {
        "drones": n,
        "converged": conv is not None,
        "converged_s": math.nan if conv is None else conv,
        "residual_rms_m": float(np.sqrt(np.mean(tail ** 2))),
        "residual_max_m": float(tail.max()),
        "final_max_gap_m": s["final_max_gap_m"],
        "cap_s_per_drone": res.capped_drone_s / n,
        "max_abs_omega_radps": s["max_abs_omega_radps"],
        "omega_saturated_s_per_drone": s["omega_saturated_s_per_drone"],
    }


def fly_chunk(runs: list[tuple[int, int, dict]]) -> list[dict[str, Any]]:
    """Fly ``(index, seed, config as JSON data)`` runs as one batch; their metrics rows.
    What a worker executes (plain data in and out, so it pickles to any cluster)."""
    parsed: dict[str, Any] = {}
    pairs = []
    for _, seed, data in runs:
        key = json.dumps(data, sort_keys=True)
        if key not in parsed:
            parsed[key] = parse_config(data)
        pairs.append((parsed[key], seed))
    results = batch(pairs).run_batch()
    return [{"run": index, **metrics(res)} for (index, _, _), res in
            zip(runs, results, strict=True)]


def plan_chunks(sweep: Sweep, workers: int) -> list[list[int]]:
    """Run indices per chunk: runs that share a batch structure, in run order, in chunks of
    ``chunk_runs``. By default each structure's runs are split into as few equal chunks as
    keep every worker busy and no chunk above ``MAX_AUTO_DRONES`` drones: a batch steps
    faster the larger it is, up to about that size (1 000 default_8 runs on two workers: two
    chunks of 4 000 drones took 0.81 of the time of four of 2 000). The price is coarse
    progress and resumption: a stopped sweep flies its unfinished chunks again whole."""
    groups: dict[tuple, list[int]] = defaultdict(list)
    for run in sweep.runs:
        groups[structure_key(run.cfg)].append(run.index)
    workers = max(workers, 1)
    chunks = []
    for idx in groups.values():
        size = sweep.spec.chunk_runs
        if size is None:
            drones = sum(len(sweep.runs[i].cfg.drones) for i in idx)
            rounds = math.ceil(drones / (workers * MAX_AUTO_DRONES))
            size = math.ceil(len(idx) / (workers * rounds))
        chunks += [idx[k:k + size] for k in range(0, len(idx), size)]
    return chunks


def _column_type(values: list[Any]) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int64"
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return "float64"
    return "string"


class Results:
    """A sweep's results folder (see the module docstring)."""

    def __init__(self, out: Path, sweep: Sweep, workers: int) -> None:
        self.out, self.sweep = Path(out), sweep
        self.manifest = self.out / "sweep.json"
        self.chunk_dir = self.out / "chunks"
        if self.manifest.exists():
            old = json.loads(self.manifest.read_text())
            if old.get("digest") != sweep.digest:
                raise SweepError(f"{out} holds another sweep ({old.get('name')!r}, digest "
                                 f"{old.get('digest')}); use a new --out folder")
            self.chunks = old["chunks"]  # the plan it started with: resume by it
        else:
            self.chunks = plan_chunks(sweep, workers)
        self.axis_types = {a: _column_type([r.values[a] for r in sweep.runs])
                           for a in sweep.spec.axes}

    def path(self, k: int) -> Path:
        return self.chunk_dir / f"chunk-{k:05d}.parquet"

    def pending(self) -> list[int]:
        return [k for k in range(len(self.chunks)) if not self.path(k).exists()]

    def start(self) -> None:
        self.chunk_dir.mkdir(parents=True, exist_ok=True)
        if not self.manifest.exists():
            s = self.sweep
            data = {"name": s.spec.name, "digest": s.digest, "source": s.source,
                    "spec": s.spec.model_dump(mode="json"),
                    "base": s.base.model_dump(mode="json"), "axes": s.spec.axes,
                    "runs": len(s.runs), "chunks": self.chunks,
                    "created_unix_s": time.time()}
            with replacing(self.manifest) as part:
                part.write_text(json.dumps(data, indent=1))

    def schema(self):
        import pyarrow as pa

        kinds = {"bool": pa.bool_(), "int64": pa.int64(), "float64": pa.float64(),
                 "string": pa.string()}
        fields = [pa.field("run", pa.int64()), pa.field("chunk", pa.int64()),
                  pa.field("seed", pa.int64())]
        fields += [pa.field(a, kinds[t]) for a, t in self.axis_types.items()]
        fields += [pa.field(m, pa.int64() if m == "drones" else
                            pa.bool_() if m == "converged" else pa.float64()) for m in METRICS]
        return pa.schema(fields)

    def write(self, k: int, rows: list[dict[str, Any]]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        runs = self.sweep.runs
        full = []
        for row in rows:
            run = runs[row["run"]]
            values = {a: (v if self.axis_types[a] != "string" or isinstance(v, str)
                          else json.dumps(v)) for a, v in run.values.items()}
            full.append({"run": run.index, "chunk": k, "seed": run.seed, **values,
                         **{m: row[m] for m in METRICS}})
        table = pa.Table.from_pylist(full, schema=self.schema())
        with replacing(self.path(k)) as part:
            pq.write_table(table, part)


def payload(sweep: Sweep, indices: list[int]) -> list[tuple[int, int, dict]]:
    dumped: dict[int, dict] = {}
    out = []
    for i in indices:
        run = sweep.runs[i]
        data = dumped.setdefault(id(run.cfg), run.cfg.model_dump(mode="json"))
        out.append((i, run.seed, data))
    return out


def run_sweep(sweep: Sweep, out: Path, workers: int = 1, scheduler: str | None = None,
              progress: bool = True, say: Callable[[str], None] = print) -> Results:
    """Fly every chunk without a file in ``out``; returns the results folder. With a
    ``scheduler`` the chunks are planned for the cluster's worker count, as they would be
    for as many local workers (same chunks, same rows)."""
    client = _connect(scheduler) if scheduler else None
    try:
        if client is not None:
            workers = max(1, len(client.scheduler_info()["workers"]))
        res = Results(out, sweep, workers)
        res.start()
        todo = res.pending()
        done_runs = len(sweep.runs) - sum(len(res.chunks[k]) for k in todo)
        where = scheduler or f"{workers} local worker{'s' * (workers != 1)}"
        if done_runs:
            say(f"resuming {sweep.spec.name}: {len(res.chunks) - len(todo)} of "
                f"{len(res.chunks)} chunks done ({done_runs} runs)")
        say(f"{sweep.spec.name}: {len(sweep.runs)} runs in {len(res.chunks)} chunks on "
            f"{where} -> {out}")
        bar = _bar(len(sweep.runs), done_runs, progress)
        try:
            chunks = (_on_dask(sweep, res, todo, client) if client is not None
                      else _locally(sweep, res, todo, workers))
            with closing(chunks):  # a pool's workers go as the loop ends, however it ends
                for k, rows in chunks:
                    res.write(k, rows)
                    bar.update(len(rows))
        finally:
            bar.close()
    finally:
        if client is not None:
            client.close()
    return res


def _bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="run", file=sys.stderr, smoothing=0.1,
                disable=not enabled, dynamic_ncols=True)


def _locally(sweep: Sweep, res: Results, todo: list[int], workers: int):
    """Yield (chunk, rows) as chunks finish on a local process pool (in-process for 1).

    Ctrl-C reaches the terminal's whole process group. A pool's worker took its interrupt as
    the running chunk's error and went on to the chunk queued behind it, which shutting the
    pool down then waited for (6 s with 3 s chunks; a default chunk is minutes), and one still
    importing printed a traceback. So the workers never act on SIGINT (started with it
    blocked, which they inherit, then ignoring it), and when this ends with chunks unfinished
    (Ctrl-C, a chunk's error) they are terminated. ``concurrent.futures`` rather than
    ``multiprocessing.Pool``: a worker that dies (the out-of-memory killer) fails the sweep
    with a ``SweepError``, where a Pool waits forever for its chunk; Python 3.11's executor
    has no public way to stop its workers, hence ``_stop``."""
    if not todo:
        return
    if workers <= 1:
        for k in todo:
            yield k, fly_chunk(payload(sweep, res.chunks[k]))
        return
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(min(workers, len(todo)), mp_context=mp.get_context("spawn"),
                               initializer=_ignore_sigint)
    futures = {}
    try:
        # the submits start the workers, which inherit this thread's mask
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            for k in todo:
                futures[pool.submit(fly_chunk, payload(sweep, res.chunks[k]))] = k
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        while futures:
            finished, _ = wait(futures, return_when=FIRST_COMPLETED)
            for f in finished:
                k = futures.pop(f)
                try:
                    rows = f.result()
                except BrokenProcessPool:
                    raise SweepError(f"a worker process died (killed, as by the out-of-memory "
                                     "killer: fewer --workers or a smaller chunk_runs) with "
                                     f"{len(futures) + 1} chunks unfinished; the finished "
                                     f"ones are in {res.out} and the same command resumes"
                                     ) from None
                yield k, rows
    finally:
        if futures:
            _stop(pool)
        pool.shutdown(wait=True, cancel_futures=True)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop(pool) -> None:
    """Terminate ``pool``'s workers, chunks and all (``_processes``: the executor's own table
    of them, there since Python 3.2; 3.14 names this ``terminate_workers``)."""
    stop = getattr(pool, "terminate_workers", None)
    if stop is not None:
        stop()
        return
    for proc in list(getattr(pool, "_processes", {}).values()):
        proc.terminate()


def _connect(scheduler: str):
    try:
        from distributed import Client
    except ImportError:
        raise SweepError("--scheduler needs Dask's `distributed`: pip install "
                         "'formation-gcs[sweep]'") from None
    try:
        return Client(scheduler, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None


def _on_dask(sweep: Sweep, res: Results, todo: list[int], client):
    """Yield (chunk, rows) as the cluster's workers finish them."""
    from distributed import as_completed

    if not todo:
        return
    futures = {client.submit(fly_chunk, payload(sweep, res.chunks[k]), pure=False,
                             key=f"fgcs-sweep-{sweep.digest}-{k}"): k for k in todo}
    try:
        for f in as_completed(futures, loop=client.loop):
            yield futures[f], f.result()
    finally:
        client.cancel(list(futures))


def estimate(sweep: Sweep, workers: int) -> dict[str, float]:
    """Drone-steps and wall time of the whole sweep, timed on a short batch of its first
    chunk's runs flown here (a sweep's cost is its drone-steps), once compiled."""
    chunks = plan_chunks(sweep, workers)
    steps = sum(len(r.cfg.drones) * round(r.cfg.sim.duration_s / r.cfg.sim.dt_s)
                for r in sweep.runs)
    first = [sweep.runs[i] for i in chunks[0]]
    sim = batch([(r.cfg, r.seed) for r in first])
    dt = first[0].cfg.sim.dt_s
    sim.run_batch(dt)  # compiles the kernels (or loads numba's cache) before the clock starts
    probe_s = max(min(2.0, first[0].cfg.sim.duration_s) - dt, dt)
    t0 = time.perf_counter()
    sim.run_batch(probe_s)
    wall = time.perf_counter() - t0
    probed = sum(len(r.cfg.drones) for r in first) * round(probe_s / first[0].cfg.sim.dt_s)
    rate = probed / wall
    return {"runs": len(sweep.runs), "chunks": len(chunks), "drone_steps": steps,
            "drone_steps_per_s": rate, "estimated_s": steps / (rate * max(workers, 1))}


def same_rows(a, b) -> bool:
    """Two results tables hold the same rows, NaN equal to NaN (a run that never converged):
    what "the same wherever it ran" means."""
    ra, rb = a.to_pylist(), b.to_pylist()
    return a.schema == b.schema and len(ra) == len(rb) and all(
        x.keys() == y.keys() and all(
            x[k] == y[k] or (isinstance(x[k], float) and math.isnan(x[k]) and math.isnan(y[k]))
            for k in x) for x, y in zip(ra, rb, strict=True))


def read_rows(out: Path):
    """Every finished row of a results folder as a pyarrow Table, in run order."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted((Path(out) / "chunks").glob("chunk-*.parquet"))
    if not files:
        raise SweepError(f"{out}: no finished chunks")
    table = pa.concat_tables([pq.read_table(f) for f in files])
    return table.sort_by("run")


__all__ = ["ConfigError", "SweepError", "estimate", "fly_chunk", "read_rows", "run_sweep",
           "same_rows"]
