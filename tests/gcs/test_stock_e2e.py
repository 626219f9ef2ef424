"""End to end with stock autopilots: three simulated ArduPlanes at ~20 m/s on parallel lines
100 m apart, 150 m out of step, 3 m/s crosswind, each flown in GUIDED by its own agent through
the station's relay. The issue asks: all neighbour gaps below 2 m for good within 150 s of
engaging, tracks inside the geofence."""

import asyncio
from pathlib import Path

from formation.config import load_config
from tests.gcs.flights import StockFlight, converged_at

CFG = Path(__file__).resolve().parents[2] / "configs" / "arduplane_3.yaml"


def test_three_stock_arduplanes_converge_within_150_s_in_a_crosswind_inside_the_fence():
    cfg = load_config(CFG)
    assert cfg.sim.wind.north_mps == 3.0 and cfg.gains.v_mps == 20.0  # the scenario asked

    async def main():
        async with StockFlight(cfg, speedup=6.0) as f:
            await f.until(2.0)
            assert all(r.state == "acked" for r in await f.engage())
            engaged = f.t_s
            await f.until(engaged + 165.0)
            return f, engaged
    f, engaged = asyncio.run(main())
    start = next(s for s in f.samples if s[0] >= engaged)[1]
    assert max(abs(start[a] - start[b]) for a, b in cfg.graph.edges) > 70.0  # out of step
    at = converged_at([s for s in f.samples if s[0] >= engaged], cfg.graph.edges, 2.0)
    assert at is not None and at - engaged <= 150.0, at
    assert at - engaged > 60.0  # not faster than the physics allows (floor ~75 s)
    lines = {d.id: d.path.origin_m[1] for d in cfg.drones}
    worst = max(abs(pos[i][1] - lines[i]) for t, _, pos in f.samples if t >= engaged
                for i in pos)
    assert worst < cfg.stock.fence_margin_m and worst < 40.0  # the oscillation, not a drift
    for a in f.agents.values():
        assert a.reports == ["formation engaged"] and a.in_control  # never disengaged
    print(f"converged {at - engaged:.1f} s after engaging; widest {worst:.1f} m off a line")
