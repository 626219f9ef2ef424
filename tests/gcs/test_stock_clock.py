"""Clock-true stock path: a flight's result does not depend on the simulation speedup.

The link between a SITL autopilot and its agent has a latency in *wall* time (TCP, SITL's
scheduler); in the drone's clock it grows with the speedup. The agent used to stamp each
neighbour's arrival with its last fix's time and the station measured transit to the autopilot
rather than to the agent, so every neighbour looked ahead by v (2 L + a fix period): on the
real ArduPlane at 4x the three planes held 1.1 / 4.1 m apart for good; here, with 5 ms each
way at 8x, 2.4 / 7.2 m. Judged from the simulated autopilots' own positions.
"""

import asyncio
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from formation.config import load_config, parse_config
from tests import CONFIGS
from tests.gcs.flights import StockFlight, converged_at
from wire.clock import PeerClock

CFG = CONFIGS / "arduplane_3.yaml"
LATENCY_WALL_S = 0.010  # each way, autopilot <-> agent
OUT_OF_STEP_M = 25.0  # the outer planes start this far ahead of and behind the middle one
FLIGHT_S = 330.0  # after engaging: ~45 s to converge, ~45 s more for the rear role's first
# hand-back, then 240 s of the steady part. Its mean wanders with the equal-airspeed limit
# cycle (the consensus's ~17 s time constant): over 80 s (a 170 s flight) five 4x flights read
# edge 2 -0.07 to +0.12 m, ~0.08 m SD, so a 1x/4x pair missed 0.2 m about one time in eight
# by chance alone; three times the window is ~0.05 m SD per flight, a miss then a 3-sigma event
STEADY_FROM_S = 90.0  # after engaging. From 70 s (the window before) the means held the first
# hand-back: 25-40 s after the gaps fall below 2 m, drone 2 overshoots to 1.1 m behind drone 3
# (the rear until then) for ~15 s and the role passes back. That swing made edge 2's mean
# -0.18 m at both speeds in four unloaded flights, and +0.03 m at 2x on a busy CI machine:
# 0.22 m from its 1x flight. From 90 s the same four flights read within 0.1 m of zero, 0.06 m
# apart at most. Eighty seconds is four swings of the slow limit cycle.
APPROACH_S = 70.0  # the approach: the largest gap's integral over this, from engaging


def _fly(speedup: float):
    data = load_config(CFG).model_dump(mode="json")
    for d, x_m in zip(data["drones"], (OUT_OF_STEP_M, 0.0, -OUT_OF_STEP_M), strict=True):
        d["initial"]["x_m"] = x_m
    cfg = parse_config(data)
    edges = [tuple(e) for e in cfg.graph.edges]

    async def main():
        async with StockFlight(cfg, speedup=speedup,
                               autopilot_latency_wall_s=LATENCY_WALL_S) as f:
            await f.until(2.0)
            assert all(r.state == "acked" for r in await f.engage())
            t0 = f.t_s
            await f.until(t0 + FLIGHT_S)
            assert all(a.in_control for a in f.agents.values()), {
                i: a.reports[-3:] for i, a in f.agents.items() if not a.in_control}
            return f.samples, t0, [a.delay.value for a in f.agents.values()]

    samples, t0, delays = asyncio.run(main())
    assert converged_at(samples, edges, 2.0) is not None  # within 2 m for good
    return approach_s(samples, edges, t0), steady_gaps(samples, edges, t0), delays


def approach_s(samples, edges, t0: float) -> float:
    """The mean approach time [s]: the integral of the largest gap over APPROACH_S from
    engaging, divided by the gap at engaging (an exponential's time constant; a step's
    time). A threshold's crossing time was not a measure: from 25 m the largest gap
    flattens near 5 m, so its crossing fell near 40.5 or 45 s at either speed (four flights
    here, 1x: 40.5 / 45.0 s, 2x: 45.1 / 40.6 s), while this integral gave 30.5-31.1 s."""
    t = np.array([st for st, _, _ in samples if t0 <= st <= t0 + APPROACH_S])
    gap = np.array([max(abs(xb[a] - xb[b]) for a, b in edges) for s_t, xb, _ in samples
                    if t0 <= s_t <= t0 + APPROACH_S])
    return float(np.sum((gap[1:] + gap[:-1]) / 2 * np.diff(t)) / gap[0])


def steady_gaps(samples, edges, t0: float) -> np.ndarray:
    tail = np.array([[xb[a] - xb[b] for a, b in edges] for t, xb, _ in samples
                     if t > t0 + STEADY_FROM_S])
    return tail.mean(axis=0)


def test_the_stock_path_converges_alike_at_two_speedups():
    """Real time and 4x, the issue's pair. The clock bug's share grows as v 2 L (speedup):
    1.2 m more on the first edge at 4x than at 1x here (three times that down the chain).
    Until the agents measured each relayed value's transit in their own clock
    (``sent_time_us``), this flew 1x and 2x only: on a machine whose two cores were busy, the
    station's round-trip transit left out the waits for a core, which grow with the speedup
    in the drone's clock, and moved the 4x and 3x steady gaps by 0.3-0.5 m. Measured since:
    beside stress-ng --cpu 2, approach 5.1 % apart and steady gaps within 0.05 m; unloaded
    3.6 % and 0.05 m (8x scatters more, up to 0.5 m: README, "Clock-true stock path"; and one
    4x flight's steady means sit ~0.1 m SD from the next's). The steady part is from
    ``STEADY_FROM_S`` to the end, after the rear role's first hand-back (see there). The
    approach is the largest gap's integral (``approach_s``): a threshold's crossing time is
    that swing too, while both must end within 2 m."""
    # the 4x flight beside the 1x one, in a process of its own (its own loop and GIL): the
    # pair takes the 1x flight's time, and each flies beside the other's load, as on CI
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        fast = pool.submit(_fly, 4.0)
        slow_at, slow_gaps, slow_delays = _fly(1.0)
        fast_at, fast_gaps, fast_delays = fast.result()
    print(f"approach 1x {slow_at:.2f} s, 4x {fast_at:.2f} s; steady gaps 1x "
          f"{slow_gaps.round(3).tolist()} m, 4x {fast_gaps.round(3).tolist()} m; command "
          f"delays 1x {np.round(slow_delays, 3).tolist()} s, 4x "
          f"{np.round(fast_delays, 3).tolist()} s")
    # each agent measured its command's delay in the autopilot's clock: the link both ways,
    # scaled by the speedup, plus this machine's scheduling (up to 50 ms of wall time here)
    for speedup, delays in ((1.0, slow_delays), (4.0, fast_delays)):
        link_s = 2 * LATENCY_WALL_S * speedup
        assert all(0.9 * link_s <= d <= link_s + 0.05 * speedup for d in delays), (
            speedup, delays)
    assert abs(fast_at - slow_at) <= 0.1 * slow_at, (slow_at, fast_at)
    assert np.all(np.abs(fast_gaps - slow_gaps) <= 0.2), (slow_gaps, fast_gaps)


def test_peer_clock_bounds_from_stamps_and_a_round_trip_removes_the_latency():
    c = PeerClock()
    # a peer running at 4x, its frames arriving 10 ms (local) after their stamps
    for k in range(20):
        local = 0.05 * k
        c.stamped(4.0 * local, local + 0.010)
    assert abs(c.rate - 4.0) < 1e-9
    # the stamps alone miss the latency: 4 x 10 ms of the peer's clock
    assert abs(c.now(2.0) - (8.0 - 0.040)) < 1e-9
    # a symmetric round trip (2 ms each way) reads the peer's clock at its midpoint
    c.exchange(4.0 * 1.001, 1.000, 1.002)
    assert abs(c.now(2.0) - 8.0) < 1e-9
    # an answer in another clock (Unix ns, say) is ignored; a reboot starts again
    c.exchange(1.7e9, 1.0, 1.002)
    assert abs(c.now(2.0) - 8.0) < 1e-9
    c.stamped(0.5, 3.0)
    assert c.now(3.0) == 0.5 and c.restarts == 1


def test_a_peer_that_stalls_and_resumes_is_not_taken_for_a_reboot():
    """SITL or a swarm on a loaded machine: the peer's clock stops for 1.5 s (local), then
    runs on from where it stopped. Its stamps never go back, so it did not reboot: the rate
    measured since the first stamp is kept (it was measured again from a second of stamps, and
    the formation failed), and once the stalled bounds have left the window the estimate is
    the peer's clock again."""
    c = PeerClock()
    for k in range(51):  # 2x, 10 Hz, 0-5 s local
        c.stamped(2.0 * 0.1 * k, 0.1 * k)
    assert abs(c.now(5.0) - 10.0) < 1e-9
    for k in range(40):  # resumed at 6.5 s local from 10.0 s of its own
        c.stamped(10.0 + 0.2 * k, 6.5 + 0.1 * k)
    assert c.restarts == 0 and c.rate > 1.7  # since the first stamp, stall included
    assert abs(c.now(10.4) - 17.8) < 0.1
