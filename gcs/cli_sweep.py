"""``fgcs sweep``: many batch flights of one base config over gains, laws, wind, graphs and
seeds (``sim.sweep``), and ``fgcs sweep report DIR`` for its HTML page."""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from gcs.cli_errors import FIGURES, SWEEP, UsageError, needs_station

SCHEDULER = re.compile(r"^(tcp|tls|inproc|ws|wss)://[^\s/]+$")


def add_sweep_parser(sub) -> None:
    sw = sub.add_parser("sweep", help="fly a sweep spec's runs (batched; local cores or a "
                        "Dask cluster); `fgcs sweep report DIR` writes its HTML page",
                        description="fgcs sweep SPEC.yaml [--out DIR] [--workers N] "
                        "[--scheduler tcp://HOST:8786] [--dry-run]  |  fgcs sweep report DIR")
    sw.add_argument("target", nargs="+", metavar="SPEC | report DIR",
                    help="a sweep spec (YAML), or `report` and a results folder")
    sw.add_argument("--out", help="results folder (default: sweeps/<name>); an existing "
                    "folder of the same sweep is resumed")
    sw.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                    help="local worker processes (default: this machine's cores)")
    sw.add_argument("--scheduler", help="a Dask scheduler, e.g. tcp://127.0.0.1:8786: the "
                    "chunks run on its workers instead (they need formation-gcs installed)")
    sw.add_argument("--dry-run", action="store_true",
                    help="print the run count and the estimated time; fly nothing")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    sw.set_defaults(func=_sweep)


def _sweep(args: argparse.Namespace) -> int:
    if args.target[0] == "report":
        if len(args.target) != 2:
            raise UsageError("report", [("report", "give one results folder: "
                                                   "fgcs sweep report DIR")])
        return _report(Path(args.target[1]))
    if len(args.target) != 1:
        raise UsageError("sweep", [("sweep", f"one spec expected, got {args.target}")])
    if args.workers < 1:
        raise UsageError("--workers", [("--workers", "must be a whole number >= 1")])
    if args.scheduler and not SCHEDULER.match(args.scheduler):
        raise UsageError("--scheduler", [("--scheduler", f"{args.scheduler!r} is not a "
                                          "scheduler address like tcp://HOST:8786")])
    from sim.sweep.spec import load_sweep

    sweep = load_sweep(args.target[0])
    if args.dry_run:
        from sim.sweep.runner import estimate

        e = estimate(sweep, args.workers)
        print(f"{sweep.spec.name}: {e['runs']} runs ({len(sweep.settings())} settings x "
              f"{len(sweep.spec.seed_list)} seeds) in {e['chunks']} chunks, "
              f"{e['drone_steps']:.3g} drone-steps")
        print(f"estimated {_duration(e['estimated_s'])} on {args.workers} local worker"
              f"{'s' * (args.workers != 1)} ({e['drone_steps_per_s'] / 1e6:.2f} M drone-steps/s"
              " each, timed here)")
        return 0
    needs_station("sweep", SWEEP, extra="sweep")
    from sim.sweep.runner import SweepError, run_sweep

    out = Path(args.out) if args.out else Path("sweeps") / sweep.spec.name
    try:
        res = run_sweep(sweep, out, args.workers, args.scheduler,
                        progress=not args.no_progress)
    except SweepError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\nstopped: the finished chunks are in {out}; the same command resumes",
              file=sys.stderr)
        return 130
    print(f"wrote {len(res.chunks)} chunks ({len(sweep.runs)} runs) to {out}; "
          f"fgcs sweep report {out}")
    return 0


def _duration(s: float) -> str:
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.1f} min"


def _report(out: Path) -> int:
    needs_station("sweep report", FIGURES + SWEEP[:1])
    from sim.sweep.report import write_report
    from sim.sweep.runner import SweepError

    try:
        path = write_report(out)
    except SweepError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {path}")
    return 0
