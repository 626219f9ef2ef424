"""End to end with stock autopilots: three simulated ArduPlanes at ~20 m/s on parallel lines
100 m apart, 150 m out of step, 3 m/s crosswind, each flown in GUIDED by its own agent through
the station's relay, gaps judged from the simulated autopilots' own x_bar. The issue asks:
with equal airspeeds, below 2 m for good within 120 s of engaging; with airspeed biases of
-0.4, +0.4, 0 m/s, within 1.25x that scenario's physical bound; below 0.5 m RMS afterwards in
both (the steady residual: over the flight's last STEADY_S, every gap); tracks inside the
geofence. The bound (``sim.bounds``) is measured on the batch plant
(unicycles at the same airspeeds, wind and gains): the ArduPlane's roll lag and TECS-like
speed loop make its real figure a little different, which the 1.25 absorbs either way."""

import asyncio

import numpy as np

from formation.config import load_config, parse_config
from sim.bounds import convergence_bound
from tests import CONFIGS
from tests.gcs.flights import StockFlight, converged_at

CFG = CONFIGS / "arduplane_3.yaml"
SPEEDUP = 4.0  # beside stress-ng --cpu 2 (2026-12-24): biases 97.1-97.6 s, 0.20-0.26 m RMS in
# three flights; equal airspeeds 116.0-116.9 s, 0.24-0.32 m in two. Until the agents measured
# each relayed value's transit in their own clock (sent_time_us) these flew at 2x: at 4x under
# that load two bias flights in three failed (0.66 and 0.73 m, or never within 2 m for good),
# the station's round-trip transit leaving out each wait for a core
FLIGHT_S = 200.0  # after engaging: ~100-115 s to converge, the rest to judge the residual
STEADY_S = 80.0


def _fly(cfg):
    async def main():
        async with StockFlight(cfg, speedup=SPEEDUP) as f:
            await f.until(2.0)
            assert all(r.state == "acked" for r in await f.engage())
            engaged = f.t_s
            await f.until(engaged + FLIGHT_S)
            return f, engaged
    f, engaged = asyncio.run(main())
    for a in f.agents.values():
        assert a.reports == ["formation engaged"] and a.in_control  # never disengaged
    samples = [s for s in f.samples if s[0] >= engaged]
    edges = [tuple(e) for e in cfg.graph.edges]
    start = samples[0][1]
    assert max(abs(start[a] - start[b]) for a, b in edges) > 70.0  # out of step
    at = converged_at(samples, edges, 2.0)
    assert at is not None, "never within 2 m for good"
    assert engaged + FLIGHT_S - at > STEADY_S  # the steady part starts after converging
    after = np.array([[xb[a] - xb[b] for a, b in edges] for t, xb, _ in samples
                      if t >= engaged + FLIGHT_S - STEADY_S])
    lines = {d.id: d.path.origin_m[1] for d in cfg.drones}
    worst = max(abs(pos[i][1] - lines[i]) for _, _, pos in samples for i in pos)
    assert worst < cfg.stock.fence_margin_m and worst < 40.0  # the oscillation, not a drift
    return at - engaged, float(np.sqrt(np.mean(after ** 2))), worst


def test_three_stock_arduplanes_converge_within_120_s_in_a_crosswind_inside_the_fence():
    cfg = load_config(CFG)
    assert cfg.sim.wind.north_mps == 3.0 and cfg.gains.v_mps == 20.0  # the scenario asked
    assert all(d.airspeed_offset_mps == 0.0 for d in cfg.drones)
    bound_s = convergence_bound(cfg).time_s
    at_s, rms_m, worst_m = _fly(cfg)
    print(f"equal airspeeds: < 2 m for good {at_s:.1f} s after engaging (bound {bound_s:.1f} s),"
          f" {rms_m:.2f} m RMS over the last {STEADY_S:.0f} s; widest {worst_m:.1f} m off a line")
    assert at_s <= 120.0, (at_s, bound_s)
    assert at_s > 0.6 * bound_s  # not faster than the physics allows
    assert rms_m < 0.5, rms_m


def test_airspeed_biases_of_a_few_tenths_leave_no_gap_on_stock_arduplanes():
    """Each plane holds AIRSPEED_CRUISE on its own sensor and flies -0.4, +0.4 and 0 m/s off
    it. The published law kept 11.9 / 4.0 m of steady gap here; speed adaptation learns each
    plane's achieved speed."""
    data = load_config(CFG).model_dump(mode="json")
    for d, bias in zip(data["drones"], (-0.4, 0.4, 0.0), strict=True):
        d["airspeed_offset_mps"] = bias
    cfg = parse_config(data)
    bound_s = convergence_bound(cfg).time_s
    at_s, rms_m, _ = _fly(cfg)
    print(f"biases -0.4/+0.4/0: < 2 m for good {at_s:.1f} s after engaging, "
          f"{at_s / bound_s:.2f} x the bound {bound_s:.1f} s; {rms_m:.2f} m RMS over the last "
          f"{STEADY_S:.0f} s")
    assert at_s <= 1.25 * bound_s, (at_s, bound_s)
    assert rms_m < 0.5, rms_m
