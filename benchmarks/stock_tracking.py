"""Stock-autopilot command mappings compared: how well each tracks the 0.6 rad/s oscillation
on the simulated ArduPlane (turn efficiency 0.7, roll lag 0.4 s), and how fast the formation
converges with it.

Run: ``make bench`` (or ``python benchmarks/stock_tracking.py [--quick]``). Flies
configs/arduplane_3.yaml (three planes, 20 m/s, 150 m out of step, 3 m/s crosswind) through the
real chain: simulated ArduPlanes <-UDP-> one agent each <-UDP-> station, at 6x real time, once
per mapping. phi - gamma is sampled at 10 Hz while the drone is in control with A > 10 m.
Prints a Markdown table for the README.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from formation.config import load_config  # noqa: E402
from tests.gcs.flights import StockFlight, converged_at  # noqa: E402


async def fly(mapping: str, seconds: float):
    cfg = load_config(ROOT / "configs" / "arduplane_3.yaml")
    errs = []
    async with StockFlight(cfg, speedup=6.0, mapping=mapping) as f:
        await f.until(2.0)
        await f.engage()
        engaged = f.t_s

        def grab():
            for a in f.agents.values():
                g = a.formation.guidance
                if a.in_control and float(g.amplitude[0]) > 10.0:
                    errs.append(float(g.phi[0] - g.gamma[0]))
        await f.until(engaged + seconds, every_s=0.1, each=grab)
        at = converged_at([s for s in f.samples if s[0] >= engaged], cfg.graph.edges, 2.0)
        eta = [a.efficiency.value for a in f.agents.values()]
    e = np.array(errs)
    return (math.sqrt(float(np.mean(e * e))), float(np.abs(e).max()),
            None if at is None else at - engaged, eta)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    seconds = 60.0 if args.quick else 165.0
    print("| mapping | φ − γ RMS [m] (A > 10 m) | max [m] | gaps < 2 m for good after "
          "engaging [s] | η estimated |")
    print("|---|---:|---:|---:|---:|")
    for mapping in ("attitude", "heading", "heading_field"):
        rms, worst, conv, eta = asyncio.run(fly(mapping, seconds))
        print(f"| {mapping} | {rms:.2f} | {worst:.1f} | "
              f"{'-' if conv is None else f'{conv:.0f}'} | {np.mean(eta):.2f} |", flush=True)


if __name__ == "__main__":
    main()
