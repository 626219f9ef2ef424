"""The stock-autopilot agent against simulated ArduPlanes over real UDP, through a station:
engage refusals with reasons, leaving GUIDED (operator, failsafe), operator disengage, the
geofence and altitude band, the bank clamp, lost telemetry, both command mappings."""

import asyncio
import math

import numpy as np

from formation.config import load_config, parse_config
from tests import CONFIGS
from tests.gcs.flights import StockFlight
from wire import formation_dialect as mavlink

CFG = CONFIGS / "arduplane_3.yaml"


def config(**stock):
    data = load_config(CFG).model_dump(mode="json")
    data["stock"].update(stock)
    return parse_config(data)


def test_engage_needs_guided_and_leaving_guided_stops_the_agent_at_once():
    async def main():
        async with StockFlight(config(), speedup=6.0) as f:
            await f.until(2.0)
            refused = await f.engage(guided=False)
            assert all(r.state == "refused" for r in refused)
            assert "mode FLY_BY_WIRE_A, not GUIDED" in refused[0].reason
            assert all(r.state == "acked" for r in await f.engage())
            await f.until(f.t_s + 3.0)
            snap = {v["sysid"]: v for v in f.station.snapshot()["vehicles"]}
            assert all(snap[i]["in_control"] for i in (1, 2, 3))
            assert snap[1]["heartbeat"]["mode"] == "GUIDED" and snap[1]["heartbeat"]["armed"]
            assert snap[1]["heartbeat"]["autopilot_name"] == "ArduPilot"
            # the agents pass on every autopilot frame, their own answers included: no gaps
            assert [snap[i]["loss_pct"] for i in (1, 2, 3)] == [0.0, 0.0, 0.0]
            sent, t0 = {i: a.commands_sent for i, a in f.agents.items()}, f.t_s
            await f.until(t0 + 2.0)
            rate = (f.agents[1].commands_sent - sent[1]) / (f.t_s - t0)
            assert rate >= 15.0  # one roll target per 20 Hz fix: well inside the 3 s timeout

            # the operator takes drone 1 to LOITER: its agent stops with the command
            await f.set_mode(mavlink.PLANE_MODE_LOITER, only=[1])
            stopped = f.agents[1].commands_sent
            assert not f.agents[1].formation.engaged
            # a failsafe takes drone 2 to RTL: its agent stops at the next HEARTBEAT
            f.planes[2].set_mode(mavlink.PLANE_MODE_RTL)
            # the operator disengages drone 3 in GUIDED: it is left loitering (no timeout-less
            # heading target, no 3 s of stale roll target)
            assert (await f.engage(False, only=[3], guided=False))[0].state == "acked"
            await f.until(f.t_s + 2.0)
            assert f.agents[1].commands_sent == stopped
            assert f.planes[1].mode == mavlink.PLANE_MODE_LOITER
            assert f.planes[2].mode == mavlink.PLANE_MODE_RTL  # no fallback over a failsafe
            assert f.planes[3].mode == mavlink.PLANE_MODE_LOITER
            assert not any(a.in_control for a in f.agents.values())
            assert "the operator set mode 12" in f.agents[1].reports[-1]
            assert "mode RTL: left GUIDED" in f.agents[2].reports[-1]
            assert f.agents[3].reports[-1] == "formation disengaged: by the operator; LOITER set"
            await f.until(f.t_s + 1.0)
            snap = {v["sysid"]: v for v in f.station.snapshot()["vehicles"]}
            assert [snap[i]["in_control"] for i in (1, 2, 3)] == [False, False, False]
            texts = [t for k, _, t in f.station.fleet.events if k == "statustext"]
            assert any("drone 2: formation disengaged: mode RTL" in t for t in texts)
    asyncio.run(main())


def test_leaving_the_fence_disengages_into_loiter_and_the_altitude_band_refuses_engage():
    async def main():
        async with StockFlight(config(fence_margin_m=12.0), speedup=6.0) as f:
            await f.until(2.0)
            r = await f.engage()
            assert all(x.state == "acked" for x in r), r
            await f.until(f.t_s + 25.0)  # drone 1 (ahead) oscillates past 12 m from its line
            a = f.agents[1]
            assert not a.formation.engaged and f.planes[1].mode == mavlink.PLANE_MODE_LOITER
            assert "from its path, fence 12 m; LOITER set" in a.reports[-1]
        async with StockFlight(config(alt_floor_m=120.0, alt_ceiling_m=300.0),
                               speedup=6.0) as f:
            await f.until(2.0)
            r = await f.engage()
            assert all(x.state == "refused" for x in r)
            assert "altitude 100 m below the floor 120 m" in r[0].reason
    asyncio.run(main())


def test_roll_targets_never_exceed_the_bank_limit_and_lost_telemetry_stops_the_agent():
    async def main():
        async with StockFlight(config(max_bank_deg=20.0), speedup=6.0) as f:
            await f.until(2.0)
            await f.engage()
            await f.until(f.t_s + 20.0)
            assert 19.0 < f.planes[1].max_forced_roll_deg <= 20.0 + 1e-6  # used, and clamped
            f.planes[1].intervals_s["GLOBAL_POSITION_INT"] = None  # its telemetry dies
            await f.until(f.t_s + 3.0)
            assert not f.agents[1].formation.engaged
            assert "no position from the autopilot for 1 s" in f.agents[1].reports[-1]
            assert f.agents[2].in_control  # the others fly on
    asyncio.run(main())


def test_both_mappings_track_the_oscillation_within_a_few_metres():
    """phi - gamma while the amplitude is above 10 m: what the README's table reports.

    At 3x: the lead-heading mapping differentiates the course, so its error grows with the
    command latency in drone time; at 6x on a loaded two-core machine that latency (this
    one process flies three planes, three agents and the station) reached 7-14 m RMS."""
    async def main(mapping):
        errs = []
        async with StockFlight(config(), speedup=3.0, mapping=mapping) as f:
            await f.until(2.0)
            await f.engage()

            def grab():
                for a in f.agents.values():
                    g = a.formation.guidance
                    if a.in_control and float(g.amplitude[0]) > 10.0:
                        errs.append(float(g.phi[0] - g.gamma[0]))
            await f.until(f.t_s + 40.0, every_s=0.1, each=grab)
            sent = f.planes[1].commands_seen
        return math.sqrt(np.mean(np.square(errs))), len(errs), sent
    rms_att, n_att, _ = asyncio.run(main("attitude"))
    rms_hdg, n_hdg, seen = asyncio.run(main("heading"))
    assert n_att > 300 and n_hdg > 300
    assert rms_att < 4.0 and rms_hdg < 4.0
    assert str(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING) in seen  # it really flew by heading


def test_the_agent_reaches_an_autopilot_listening_on_tcp_as_sitl_does():
    async def main():
        async with StockFlight(config(), speedup=6.0, tcp=True) as f:
            await f.until(2.0)
            assert all(a.ap.describe().startswith("tcp:") for a in f.agents.values())
            assert all(r.state == "acked" for r in await f.engage())
            await f.until(f.t_s + 5.0)
            snap = {v["sysid"]: v for v in f.station.snapshot()["vehicles"]}
            assert all(snap[i]["in_control"] for i in (1, 2, 3))
            assert [snap[i]["loss_pct"] for i in (1, 2, 3)] == [0.0, 0.0, 0.0]
            assert all(f.planes[i].max_forced_roll_deg > 1.0 for i in (1, 2, 3))  # it obeys
    asyncio.run(main())
