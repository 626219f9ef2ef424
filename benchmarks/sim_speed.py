"""Batch simulator speed: drone-steps per second by formation size, and the paper scenario.

Run: ``make bench`` (or ``python benchmarks/sim_speed.py [--quick]``). Prints a Markdown table
for the README. Each size runs the full guidance (observe, consensus, amplitude, field, turn
rate) and the plant on straight lines over a random spanning tree, logging every 100 steps,
for both consensus laws, with the numpy kernels and with the same kernels compiled. Memory
is the simulator's own allocation (tracemalloc), which grows linearly in N: the
moving-average ring is (window/dt) x N.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from pathlib import Path

import numpy as np

from formation.config import load_config, parse_config
from guidance.kernels import NUMPY
from guidance.pathset import LineSpec
from sim import compiled
from sim.compiled import FUSE_DRONES
from sim.simulator import Simulation

ROOT = Path(__file__).resolve().parent.parent


def _build(n: int, law: str, kernels=None) -> Simulation:
    """N drones on parallel lines 25 m apart over a random recursive spanning tree."""
    window = 1.0 if law == "paper" else 0.5
    template = parse_config({
        "drones": [{"id": 1, "path": {"type": "line"}}],
        "gains": {"v_mps": 8.0, "consensus": {"law": law, "slope_mps_per_m": 0.1,
                                              "window_periods": window}},
        "sim": {"dt_s": 0.01, "omega_limit_radps": 0.785},
    })
    rng = np.random.default_rng(0)
    edges = [(int(rng.integers(0, i)), i) for i in range(1, n)]
    return Simulation.fleet(template, [LineSpec(0.0, 25.0 * i, 0.0) for i in range(n)], edges,
                            kernels=kernels)


def memory_mib(n: int, law: str, kernels) -> float:
    """Peak Python allocation of building the simulator and running one window [MiB]."""
    _build(n, law, kernels).run(0.1)  # compiles first (numba's own allocations are not ours)
    tracemalloc.start()
    sim = _build(n, law, kernels)
    sim.run(12.0, log_every=100)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def drone_steps_per_s(n: int, law: str, min_s: float, kernels) -> float:
    """One timed run of at least ``min_s`` wall seconds, without tracemalloc (which would
    slow Python several-fold)."""
    sim = _build(n, law, kernels)
    sim.run(0.5, log_every=100)  # warm up (fills caches, first window)
    steps = max(50, int(2000 * 8 / n))
    while True:
        t0 = time.perf_counter()
        sim.run(steps * sim.dt, log_every=100)
        wall = time.perf_counter() - t0
        if wall >= min_s:
            break
        steps *= 2
    return n * (steps + 1) / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter measurements")
    args = ap.parse_args()
    min_s = 0.5 if args.quick else 2.0
    repeats = 3 if args.quick else 5
    print(f"median of {repeats} runs (range in brackets); kernels: numpy (the reference) and "
          f"the same functions compiled (sim.compiled; 'fused' from {FUSE_DRONES} drones)\n")
    print("| N | law | kernels | steps/s | drone-steps/s | memory [MiB] |")
    print("|---:|---|---|---:|---:|---:|")
    for n in (8, 100, 1000, 10000):
        for law in ("paper", "rearmost"):
            for table in (NUMPY, compiled.kernels(n)):
                rates = sorted(drone_steps_per_s(n, law, min_s, table) for _ in range(repeats))
                mid = rates[len(rates) // 2]
                print(f"| {n} | {law} | {table.name} | {mid / n:,.0f} "
                      f"({rates[0] / n:,.0f}-{rates[-1] / n:,.0f}) | {mid:,.0f} | "
                      f"{memory_mib(n, law, table):.1f} |", flush=True)
    print()
    for name in ("paper_sim_8", "default_8"):
        cfg = load_config(ROOT / "configs" / f"{name}.yaml")
        walls = []
        Simulation(cfg, 0).run(1.0)  # compiled before the clock starts
        for _ in range(repeats):
            t0 = time.perf_counter()
            Simulation(cfg, 0).run(400.0, log_every=10)
            walls.append(time.perf_counter() - t0)
        walls.sort()
        print(f"{name}: 8 drones, 400 s simulated at dt 0.01 (40 001 steps), logged every 10: "
              f"{walls[len(walls) // 2]:.2f} s wall ({walls[0]:.2f}-{walls[-1]:.2f})")


if __name__ == "__main__":
    main()
