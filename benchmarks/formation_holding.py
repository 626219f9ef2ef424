"""Formation holding under what real flights have: wind and airspeed mismatch, per law.

Run: ``python benchmarks/formation_holding.py [--seeds N] [--quick]`` (``make bench`` runs it).
Each scenario is flown by the batch simulator for seeds 0..N-1 under three laws: the paper's
(the reference, unchanged), ``rearmost`` without speed adaptation, and ``rearmost`` with it
(``speed_adapt_s``, the product's), and on wind_mismatch_8 the ``meeting`` law (the bound's
plan on each drone's calibrated speed curve). Beside every measured time
stands the scenario's physical
bound for that seed (``sim.bounds``: the drone pair that must close the most ground at its
fastest closing speed, measured on the plant, plus path capture and one window). "Converged"
is the first time after which every neighbour gap stays below 1 m; the residual is the RMS of
the largest gap after that (or the last 60 s when it never converged); the mean gap over the
last 100 s is the steady gap (gusts keep it moving: "< 1 m for good" is then a harsh test).
Prints a Markdown table for the README.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from formation.config import load_config, parse_config  # noqa: E402
from sim.bounds import convergence_bound  # noqa: E402
from sim.simulator import Simulation  # noqa: E402

CONFIGS = ROOT / "configs"
MEETING = "meeting (calibrated curves)"
LAWS = ("paper", "rearmost", "rearmost + speed adaptation")


def scenario(name: str, base: str, wind_mps: float = 0.0, offsets: bool | None = None,
             product: str | None = None, laws: tuple[str, ...] = LAWS):
    """``product``: a config of the same flight whose gains the product's row flies (else the
    scenario's own adaptive settings, else wind_mismatch_8's); ``laws``: the rows flown."""
    data = load_config(CONFIGS / base).model_dump(mode="json")
    if wind_mps:
        data["sim"]["wind"] = {"east_mps": 0.0, "north_mps": wind_mps}
    if offsets is False:
        for d in data["drones"]:
            d["airspeed_offset_mps"] = 0.0
    own = load_config(CONFIGS / product).model_dump(mode="json") if product else None
    return name, data, own, laws


SCENARIOS = [
    scenario("default_8", "default_8.yaml"),
    scenario("4 m/s crosswind, equal airspeeds", "wind_mismatch_8.yaml", offsets=False),
    scenario("wind_mismatch_8 (4 m/s crosswind, ±1 m/s)", "wind_mismatch_8.yaml",
             laws=(*LAWS, MEETING)),
    scenario("paper_flight_2 (3.5 m/s crosswind, gusts, ±0.1 m/s)", "paper_flight_2.yaml",
             product="paper_flight_2_holding.yaml"),
]


def law(data: dict, which: str, adapted_from: dict, own: dict | None = None) -> dict:
    """The scenario flown by ``which``: its own gains with the law switched (the product's
    row: the scenario's ``own`` product config where it has one)."""
    if own is not None and which not in ("paper", "rearmost"):
        return own
    d = {**data, "gains": {**data["gains"], "consensus": dict(data["gains"]["consensus"])}}
    c = d["gains"]["consensus"]
    product = adapted_from["gains"]["consensus"]
    if which == "paper":
        c.update(law="paper", speed_adapt_s=0.0, damping_s=0.0)
    elif which == "rearmost":
        c.update(law="rearmost", speed_adapt_s=0.0, damping_s=0.0)
    elif which == MEETING:
        c.update(law="meeting")
    else:  # the product's: the scenario's own adaptive settings, else default_8's
        c.update(law="rearmost")
        if not c.get("speed_adapt_s"):
            for k in ("speed_adapt_s", "damping_s", "slope_mps_per_m", "window_periods"):
                c[k] = product[k]
        d["gains"]["amplitude"] = {**d["gains"]["amplitude"], "law": "exact"}
    return d


def fly(data: dict, seed: int, duration_s: float):
    cfg = parse_config(data)
    res = Simulation(cfg, seed).run(duration_s, log_every=10)
    conv = res.converged_at()
    gaps = res.max_gap_m
    tail = gaps[res.gap_t_s > (conv if conv is not None else res.gap_t_s[-1] - 60.0)]
    steady = gaps[res.gap_t_s > res.gap_t_s[-1] - 100.0]
    return (conv, float(np.sqrt(np.mean(tail ** 2))), convergence_bound(cfg, seed).time_s,
            float(steady.mean()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="2 seeds, for a smoke run")
    ap.add_argument("--scenario", default="", help="only scenarios whose name contains this")
    ap.add_argument("--law", default="", help="only laws whose name contains this")
    ap.add_argument("--per-seed", action="store_true",
                    help="also each seed's bound, time, ratio and residual (README tables)")
    args = ap.parse_args()
    seeds = range(2 if args.quick else args.seeds)
    product = load_config(CONFIGS / "wind_mismatch_8.yaml").model_dump(mode="json")
    print("| law | scenario | bound [s] | converged (< 1 m for good) [s] | / bound (worst) | "
          "residual RMS after [m] (worst) | mean gap, last 100 s [m] (worst) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, data, own, laws in SCENARIOS:
        if args.scenario not in name:
            continue
        duration = max(400.0, float(data["sim"]["duration_s"]))
        for which in laws:
            if args.law not in which:
                continue
            runs = [fly(law(data, which, product, own), s, duration) for s in seeds]
            bounds = [b for _, _, b, _ in runs]
            conv = [c for c, _, _, _ in runs]
            ratio = max((c if c is not None else math.inf) / b for c, _, b, _ in runs)
            done = [c for c in conv if c is not None]
            conv_txt = (f"{min(done):.0f}–{max(done):.0f}" if done else "never") + (
                f" ({len(conv) - len(done)} never)" if done and len(done) < len(conv) else "")
            print(f"| {which} | {name} | {min(bounds):.0f}–{max(bounds):.0f} | {conv_txt} | "
                  f"{ratio:.2f} | {max(r for _, r, _, _ in runs):.2f} | "
                  f"{max(m for _, _, _, m in runs):.2f} |", flush=True)
            if args.per_seed:
                for s, (c, r, b, m) in zip(seeds, runs, strict=True):
                    c_txt = "never" if c is None else f"{c:.1f} s ({c / b:.2f}x)"
                    print(f"  seed {s}: bound {b:.1f} s, converged {c_txt}, residual "
                          f"{r:.2f} m, mean gap {m:.2f} m", flush=True)


if __name__ == "__main__":
    main()
