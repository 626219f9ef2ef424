"""A drone that leaves the formation leaves the consensus, over the real relay.

Disengaging drone 3 of default_8 (a hub of the tree) used to hold everyone back: its agent kept
relaying a frozen rearmost estimate, drones 4-8 went to the amplitude cap, a 60 m gap opened on
3-5 and the Alerts card said nothing. Now a disengaged drone is not relayed and offers no
estimate, the tree's parts converge on their own, and the alerts say so.
"""

import asyncio

import numpy as np

from formation.config import load_config
from gcs.core.station import Station
from sim.swarm import Swarm, build_drones
from tests import CONFIGS
from tests.gcs.flights import MAX_LAG_WALL_S
from wire import formation_dialect as mavlink
from wire.messages import AGENT_COMPID

CFG = CONFIGS / "default_8.yaml"
SPEEDUP = 2.0
OUT_AT_S, BACK_AT_S, END_S = 60.0, 75.0, 95.0  # drone time: converged by 60 s


def test_a_hub_drone_disengaged_for_15_s_disturbs_nobody_and_is_alerted():
    cfg = load_config(CFG)

    async def scenario():
        station = Station(cfg, ["udpin:127.0.0.1:0"])
        addr = await station.start()
        stop = asyncio.Event()
        relay = asyncio.create_task(station.run(stop))
        swarm = Swarm(build_drones(cfg, 0), cfg.sim.dt_s)
        flying = asyncio.create_task(swarm.run(addr, END_S, SPEEDUP,
                                               max_lag_wall_s=MAX_LAG_WALL_S))
        agents = {d.sysid: d.agent for d in swarm.drones}
        samples = []  # (t, {sysid: A}, {sysid: x_bar})

        async def until(t_s):
            while swarm.t_s < t_s:
                await asyncio.sleep(0.05)
                samples.append((swarm.t_s,
                                {i: float(a.guidance.amplitude[0]) for i, a in agents.items()},
                                {i: float(a.guidance.x_bar[0]) for i, a in agents.items()}))

        async def engage(on: bool):
            r = await station.requests.command(3, mavlink.MAV_CMD_FORMATION_ENGAGE,
                                               (1.0 if on else 0.0,), compid=AGENT_COMPID)
            assert r.state == "acked", r

        await until(OUT_AT_S)
        await engage(False)
        await until(BACK_AT_S)
        await engage(True)
        await until(END_S - 1.0)
        await flying
        stop.set()
        await relay
        station.close()
        return station, samples

    station, samples = asyncio.run(scenario())
    before = [s for s in samples if OUT_AT_S - 5.0 <= s[0] < OUT_AT_S]
    out = [s for s in samples if OUT_AT_S <= s[0] < BACK_AT_S + 10.0]
    others = [i for i in cfg.ids if i != 3]
    for i in others:  # nobody is sent to the cap: amplitudes rise by less than 2 m
        a0 = max(s[1][i] for s in before)
        assert max(s[1][i] for s in out) - a0 < 2.0, (i, a0, max(s[1][i] for s in out))
    untouched = [(a, b) for a, b in station.edges if 3 not in (a, b)]
    worst = max(abs(s[2][a] - s[2][b]) for s in out for a, b in untouched)
    assert worst < 2.0, worst
    end = [s for s in samples if s[0] > END_S - 6.0]
    assert max(abs(s[2][a] - s[2][b]) for s in end for a, b in station.edges) < 2.0
    texts = [t for k, _, t in station.fleet.events if k == "alert"]
    assert any("raised: drone 3 is out of the formation" in t for t in texts), texts
    assert any("cleared: drone 3 is out of the formation" in t for t in texts), texts
    split = [t for t in texts if "graph disconnected by [3]" in t]
    assert any(t.startswith("raised") for t in split) and any(
        t.startswith("cleared") for t in split), split
    assert not any("diverging" in t for t in texts), [t for t in texts if "diverging" in t]
    assert np.isfinite(worst)
