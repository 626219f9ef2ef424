"""A simulated drone as a MAVLink vehicle: telemetry in MAVLink units, commands, assignments."""

import math

import pymap3d
import pytest

from formation.config import load_config
from guidance.pathset import LineSpec
from sim.swarm import build_drones
from tests import CONFIGS
from wire import formation_dialect as mavlink
from wire.codec import Codec
from wire.messages import AGENT_COMPID, Assignment


@pytest.fixture
def drone():
    cfg = load_config(CONFIGS / "delta_3.yaml")
    d = build_drones(cfg, seed=0, only={2})[0]
    for k in range(300):
        d.step(k * 0.01, 0.01)
    return cfg, d


def _wire(msg, sysid=2, comp=1):
    """Through real bytes, as the station would receive it."""
    (got,) = Codec(255, 190).decode(Codec(sysid, comp).encode(msg))
    return got


def test_global_position_is_geodetic_of_local_enu(drone):
    cfg, d = drone
    m = _wire(d.message("GLOBAL_POSITION_INT", 3.0))
    e, n, _ = pymap3d.geodetic2enu(m.lat / 1e7, m.lon / 1e7, m.alt / 1e3, cfg.home.lat_deg,
                                   cfg.home.lon_deg, cfg.home.alt_m)
    assert e == pytest.approx(d.plant.px[0], abs=0.02) and n == pytest.approx(d.plant.py[0],
                                                                              abs=0.02)
    vx, vy = (float(v[0]) for v in d.plant.velocity())
    assert (m.vx / 100, m.vy / 100) == pytest.approx((vy, vx), abs=0.01)  # NED: x north
    assert m.hdg / 100 == pytest.approx(math.degrees(math.atan2(vx, vy)) % 360, abs=0.01)
    assert m.time_boot_ms == 3000


def test_attitude_yaw_is_from_north_clockwise(drone):
    _, d = drone
    m = _wire(d.message("ATTITUDE", 3.0))
    assert m.yaw == pytest.approx((math.pi / 2 - d.plant.theta[0]) % (2 * math.pi), abs=1e-6)


def test_heartbeat_says_fixed_wing(drone):
    m = _wire(drone[1].message("HEARTBEAT", 3.0))
    assert m.type == mavlink.MAV_TYPE_FIXED_WING and m.get_srcSystem() == 2


def test_the_formation_component_announces_itself_once_a_second(drone):
    _, d = drone
    ticks = [3.0 + k * 0.01 for k in range(400)]  # 3 s to 7 s of drone time
    sent = [(t, comp, m.get_type()) for t in ticks for comp, m in d.due(t)]
    agent_hbs = [t for t, comp, name in sent if (comp, name) == (AGENT_COMPID, "HEARTBEAT")
                 and t >= 4.0]  # once caught up
    assert len(agent_hbs) == 3  # 4, 5, 6 s: a stock GCS lists component 191
    hb = _wire(d.message("AGENT_HEARTBEAT", 3.0), comp=AGENT_COMPID)
    assert hb.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID and hb.get_srcComponent() == 191


def test_set_message_interval_is_acknowledged_and_applied(drone):
    _, d = drone
    cmd = mavlink.MAVLink_command_long_message(2, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                               mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                               50000, 0, 0, 0, 0, 0)
    (comp, ack), = d.handle(_wire(cmd, 255, 190), 3.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.command == 511 and comp == 1
    for t in range(301, 400):
        d.due(t * 0.01)
    sent = [m.get_type() for t in range(400, 600) for _, m in d.due(t * 0.01)]
    assert sent.count("GLOBAL_POSITION_INT") == 40  # 20 Hz, over 2 s in steady state
    stop = mavlink.MAVLink_command_long_message(
        2, 1, 511, 0, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0, 0, 0, 0, 0, 0)
    stop.param2 = -1
    d.handle(_wire(stop, 255, 190), 4.0)
    assert "GLOBAL_POSITION_INT" not in [m.get_type() for _, m in d.due(10.0)]
    unknown = mavlink.MAVLink_command_long_message(2, 1, 511, 0, 9999, 1000, 0, 0, 0, 0, 0)
    assert d.handle(_wire(unknown, 255, 190), 4.0)[0][1].result == mavlink.MAV_RESULT_DENIED


def test_assignment_over_mavlink_is_acknowledged(drone):
    _, d = drone
    a = Assignment(2, 3, LineSpec(30, 5, 0.0), (1, 3)).to_message()
    (comp, ack), = d.handle(_wire(a, 255, 190), 3.0)
    assert comp == AGENT_COMPID and ack.result == mavlink.FORMATION_ASSIGNMENT_RESULT_ACCEPTED
    assert d.agent.revision == 3 and d.agent.path == LineSpec(30, 5, 0.0)
    bad = Assignment(2, 4, LineSpec(0, 0, 0), (1,)).to_message()
    bad.path_type = 7
    (_, ack), = d.handle(_wire(bad, 255, 190), 3.1)
    assert ack.result == mavlink.FORMATION_ASSIGNMENT_RESULT_INVALID and d.agent.revision == 3


def test_messages_for_other_drones_are_ignored(drone):
    _, d = drone
    a = Assignment(3, 9, LineSpec(0, 0, 0), (2,)).to_message()
    assert d.handle(_wire(a, 255, 190), 3.0) == [] and d.agent.revision == 0
