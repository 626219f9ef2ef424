"""Sweep speed: 1 000 runs of default_8 x 400 s (dt 0.01) on this machine, local, and the same
chunks on a 2-worker Dask LocalCluster (identical rows).

Run: ``python benchmarks/sweep_speed.py [--runs N] [--workers W] [--chunk-runs K]
[--no-dask]``. The sweep is the issue's: default_8 flown for seeds 0..N-1 (3.2e8 drone-steps at
N = 1 000), through ``fgcs sweep``'s own runner (spec, chunk plan unless ``--chunk-runs``,
process pool, Parquet). Prints the wall time, runs/s and drone-steps/s beside the issue's
target (<= 30 s), then whether the Dask rows equal the local ones. Wall times on this 2-core
VM vary by about +-15 % from run to run.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import yaml  # noqa: E402

from sim.sweep.runner import read_rows, run_sweep, same_rows  # noqa: E402
from sim.sweep.spec import load_sweep  # noqa: E402

TARGET_S = 30.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk-runs", type=int, default=None,
                    help="runs per chunk (default: the runner's own plan)")
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "speed.yaml"
        spec.write_text(yaml.safe_dump({"name": "speed", "base": str(ROOT / "configs" /
                                                                     "default_8.yaml"),
                                        "duration_s": 400, "seeds": args.runs,
                                        **({"chunk_runs": args.chunk_runs}
                                           if args.chunk_runs else {})}))
        sweep = load_sweep(spec)
        steps = sum(len(r.cfg.drones) * round(r.cfg.sim.duration_s / r.cfg.sim.dt_s)
                    for r in sweep.runs)
        quiet = {"progress": False, "say": lambda s: None}
        t0 = time.perf_counter()
        local = run_sweep(sweep, Path(tmp) / "local", workers=args.workers, **quiet)
        wall = time.perf_counter() - t0
        rows = read_rows(local.out)
        conv = [r["converged_s"] for r in rows.to_pylist() if r["converged"]]
        print("| runs | workers | chunks | drone-steps | wall [s] | runs/s | "
              "drone-steps/s | target |")
        print("|---:|---:|---:|---:|---:|---:|---:|---|")
        print(f"| {args.runs} | {args.workers} | {len(local.chunks)} | {steps:.2e} | "
              f"{wall:.1f} | {args.runs / wall:.1f} | {steps / wall / 1e6:.2f} M | "
              f"<= {TARGET_S:.0f} s: {'met' if wall <= TARGET_S else 'missed'} |")
        print(f"\nconverged {len(conv)} of {args.runs}; {min(conv):.1f}-{max(conv):.1f} s")
        if args.no_dask:
            return
        from distributed import LocalCluster

        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as cluster:
            t0 = time.perf_counter()
            remote = run_sweep(sweep, Path(tmp) / "dask", scheduler=cluster.scheduler_address,
                               **quiet)
            dask_wall = time.perf_counter() - t0
        print(f"Dask LocalCluster ({args.workers} workers): {dask_wall:.1f} s, rows identical "
              f"to the local run: {same_rows(rows, read_rows(remote.out))}")


if __name__ == "__main__":
    main()
