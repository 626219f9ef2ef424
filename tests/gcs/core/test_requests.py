"""Requests with answers, end to end over loopback: parameters, assignments, commands."""

import asyncio

from formation.config import load_config
from gcs.core.station import Station
from guidance.pathset import LineSpec
from sim.swarm import Swarm, build_drones
from tests import CONFIGS
from wire import formation_dialect as mavlink
from wire.messages import AGENT_COMPID, Assignment, Flags

CFG = load_config(CONFIGS / "delta_3.yaml")


def test_requests_get_their_own_answers():
    async def scenario():
        station = Station(CFG, ["udpin:127.0.0.1:0"])
        addr = await station.start()
        stop = asyncio.Event()
        relay = asyncio.create_task(station.run(stop))
        swarm = Swarm(build_drones(CFG, 0), CFG.sim.dt_s)
        flying = asyncio.create_task(swarm.run(addr, 30.0, speedup=5.0))
        while len(station.vehicles) < 3:
            await asyncio.sleep(0.05)
        r = station.requests
        out = {}
        out["set"] = await asyncio.gather(*(r.set_param(i, "FORM_SLOPE", 0.1) for i in (1, 2, 3)))
        out["refused"] = await r.set_param(2, "FORM_AMAX", 99.0)
        out["read"] = await r.read_param(3, "FORM_SLOPE")
        path = LineSpec(0.0, 30.0, 0.25)
        out["assign"] = await r.push_assignment(Assignment(2, 4, path, (1, 3)))
        out["old"] = await r.push_assignment(Assignment(2, 3, path, (1, 3)))
        out["cmd"] = await r.command(1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                     (mavlink.MAVLINK_MSG_ID_VFR_HUD, 500_000))
        out["bad_cmd"] = await r.command(1, mavlink.MAV_CMD_NAV_TAKEOFF)
        out["unknown"] = await r.set_param(9, "FORM_SLOPE", 0.1)
        out["disengage"] = await r.command(3, mavlink.MAV_CMD_FORMATION_ENGAGE, (0,),
                                           compid=AGENT_COMPID)
        # 3 s of drone time, in the drones' clock (a late ticker is behind the wall's):
        # A decays (filter at 2 rad/s)
        off_s = swarm.t_s
        while swarm.t_s < off_s + 3.0:
            await asyncio.sleep(0.02)
        out["a_off"] = swarm.drones[2].agent.guidance.amplitude[0]
        out["engaged_flag"] = station.vehicles[3].status.flags & Flags.ENGAGED
        await flying
        out["gone"] = await r.set_param(1, "FORM_SLOPE", 0.2, timeout_s=0.1, retries=1)
        stop.set()
        await relay
        station.close()
        return out, swarm

    out, swarm = asyncio.run(scenario())
    assert [x.state for x in out["set"]] == ["acked"] * 3
    assert all(abs(d.agent.gains.slope - 0.1) < 1e-6 for d in swarm.drones)
    assert out["refused"].state == "refused" and "exceeds v/w" in out["refused"].reason
    assert out["read"].ok and abs(out["read"].value - 0.1) < 1e-6
    assert out["assign"].ok
    d2 = swarm.drones[1].agent
    assert d2.revision == 4 and d2.path == LineSpec(0.0, 30.0, 0.25)
    assert out["old"].state == "refused" and out["old"].reason == "old_revision"
    assert out["cmd"].ok and swarm.drones[0].intervals_s["VFR_HUD"] == 0.5
    assert out["bad_cmd"].state == "refused" and out["bad_cmd"].reason == "MAV_RESULT_UNSUPPORTED"
    assert out["unknown"].state == "not_connected"
    assert out["disengage"].ok and not swarm.drones[2].agent.engaged
    assert out["a_off"] < 0.05 and not out["engaged_flag"]
    assert out["gone"].state == "timed_out"
