"""The stock path while its process stalls: what a starved machine does to the clocks.

One process flies three simulated ArduPlanes, their agents and a station (the tests' harness,
``tests.gcs.flights.StockFlight``), configs/arduplane_3.yaml with the airspeed biases
-0.4 / +0.4 / 0 m/s. A task blocks the loop ``--stall-ms`` in every ``--every-ms`` (wall), as
a stopped process or a VM's stolen time would: the planes' clock stops with it. Prints, for
values the guidance used from 10 s after start:

- how much younger each agent took its neighbours' values for than they were: the stamp it
  gave each arrival (its estimate of the autopilot's clock) minus the planes' clock at the
  read [s of the planes' clock];
- how far ahead of the planes' clock each FORMATION_STATUS was stamped when it left;
- the neighbour x_bar each agent used minus that neighbour's own x_bar then [m];
- the flight's result as the e2e test judges it: < 2 m for good after engaging [s] and the
  RMS of every gap over the last 80 s of 200 [m].

Run: ``python benchmarks/stock_stalls.py [--stall-ms 80 --every-ms 300 --speedup 4]``;
``--stall-ms 0`` flies without stalls.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from airborne.agent import FormationAgent  # noqa: E402
from formation.config import load_config, parse_config  # noqa: E402
from tests.gcs.flights import StockFlight, converged_at  # noqa: E402

FLIGHT_S, STEADY_S, FROM_S = 200.0, 80.0, 10.0


def biased_config():
    data = load_config(ROOT / "configs" / "arduplane_3.yaml").model_dump(mode="json")
    for d, bias in zip(data["drones"], (-0.4, 0.4, 0.0), strict=True):
        d["airspeed_offset_mps"] = bias
    return parse_config(data)


async def stall_the_loop(stop: asyncio.Event, stall_s: float, every_s: float) -> None:
    while not stop.is_set():
        await asyncio.sleep(every_s - stall_s)
        time.sleep(stall_s)  # blocks planes, agents and station alike


async def fly(cfg, speedup: float, stall_s: float, every_s: float) -> dict:
    read_at: dict[int, float] = {}
    out = {"young_s": [], "status_ahead_s": [], "x_bar_m": []}
    on_neighbour, values = FormationAgent.on_neighbour, FormationAgent._neighbour_values
    async with StockFlight(cfg, speedup=speedup) as f:
        def heard(agent, ns, now_s):
            stored = on_neighbour(agent, ns, now_s)
            if stored:
                read_at[id(ns)] = f.t_s
            return stored

        def used(agent, now_s):
            nb, fresh = values(agent, now_s)
            if now_s > FROM_S:
                for j, sysid in enumerate(agent.neighbours):
                    h, other = agent.heard.get(sysid), f.agents[sysid]
                    if h is not None and id(h.state) in read_at:
                        out["young_s"].append(h.received_s - read_at[id(h.state)])
                    if other.fix is not None:
                        g = other.formation.guidance
                        own = g.x_bar[0] + g.x_bar_dot[0] * (now_s - other.fix["t_s"])
                        out["x_bar_m"].append(float(nb.x_bar[j] - own))
            return nb, fresh

        def watched(send):
            def send_status_too(msg, *a, **kw):
                if msg.get_type() == "FORMATION_STATUS" and f.t_s > FROM_S:
                    out["status_ahead_s"].append(msg.time_boot_ms / 1000 - f.t_s)
                return send(msg, *a, **kw)
            return send_status_too

        for a in f.agents.values():
            a.station.send = watched(a.station.send)
        FormationAgent.on_neighbour, FormationAgent._neighbour_values = heard, used
        stop = asyncio.Event()
        stalls = (asyncio.create_task(stall_the_loop(stop, stall_s, every_s)) if stall_s > 0
                  else None)
        try:
            await f.until(2.0)
            await f.engage()
            engaged = f.t_s
            await f.until(engaged + FLIGHT_S)
        finally:
            stop.set()
            if stalls is not None:
                await stalls
            FormationAgent.on_neighbour, FormationAgent._neighbour_values = on_neighbour, values
    edges = [tuple(e) for e in cfg.graph.edges]
    samples = [s for s in f.samples if s[0] >= engaged]
    at = converged_at(samples, edges, 2.0)
    tail = np.array([[xb[a] - xb[b] for a, b in edges] for t, xb, _ in samples
                     if t >= engaged + FLIGHT_S - STEADY_S])
    out["converged_s"] = None if at is None else at - engaged
    out["residual_m"] = float(np.sqrt(np.mean(tail ** 2)))
    return out


def spread(values) -> str:
    v = np.asarray(values)
    return (f"p50 {np.median(v):+.3f}, p95 {np.percentile(v, 95):+.3f}, "
            f"max {v.max():+.3f}, min {v.min():+.3f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--stall-ms", type=float, default=80.0)
    ap.add_argument("--every-ms", type=float, default=300.0)
    ap.add_argument("--speedup", type=float, default=4.0)
    args = ap.parse_args()
    r = asyncio.run(fly(biased_config(), args.speedup, args.stall_ms / 1000,
                        args.every_ms / 1000))
    print(f"{args.speedup:g}x, stalls of {args.stall_ms:g} ms every {args.every_ms:g} ms")
    print(f"  neighbour stamps younger than the planes' clock [s]: {spread(r['young_s'])}")
    print(f"  statuses stamped ahead of it [s]:                   "
          f"{spread(r['status_ahead_s'])}")
    print(f"  neighbour x_bar used - its own [m]:                 {spread(r['x_bar_m'])}")
    conv = "never" if r["converged_s"] is None else f"{r['converged_s']:.1f} s"
    print(f"  < 2 m for good after engaging: {conv}; residual {r['residual_m']:.2f} m RMS")


if __name__ == "__main__":
    main()
