"""The simulated ArduPlane over real UDP: a GCS socket on loopback talks MAVLink to it as to
a stock plane (modes, GUIDED overrides and their timeout, the type_mask trap, the heading
loop, arming rules, parameters, streams)."""

import asyncio
import math

import pytest

from formation.sections import ArduPlaneSim
from sim.arduplane import ArduPlane
from sim.dynamics import Wind
from sim.swarm import Swarm
from wire import formation_dialect as mavlink
from wire.codec import Codec

HOME = (37.0, -3.5, 700.0)
M = mavlink
SPEEDUP = 10.0


class Gcs(asyncio.DatagramProtocol):
    """The ground side: one codec, every message kept with the flight time it arrived."""

    def __init__(self, swarm: Swarm) -> None:
        self.swarm, self.codec = swarm, Codec(255, 190)
        self.got: list[tuple[float, object]] = []
        self.peer = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data, addr) -> None:
        self.peer = addr
        self.got.extend((self.swarm.t_s, m) for m in self.codec.decode(data))

    def send(self, msg) -> None:
        self.transport.sendto(self.codec.encode(msg), self.peer)

    async def wait(self, kind: str, pred=lambda m: True, within_s: float = 5.0, since=None):
        """The first ``kind`` arriving from now on (or since message ``since``) that
        satisfies ``pred``, within ``within_s`` of flight time."""
        start, seen = self.swarm.t_s, len(self.got) if since is None else since
        while self.swarm.t_s < start + within_s:
            for _, m in self.got[seen:]:
                if m.get_type() == kind and pred(m):
                    return m
            seen = len(self.got)
            await asyncio.sleep(0.005)
        raise AssertionError(f"no {kind} within {within_s} s of flight")

    async def command(self, command: int, *params, as_int: bool = False) -> int:
        p = (list(params) + [0.0] * 7)[:7]
        self.sent_at = len(self.got)
        if as_int:
            self.send(M.MAVLink_command_int_message(1, 1, 0, command, 0, 0, p[0], p[1], p[2],
                                                    p[3], int(p[4]), int(p[5]), p[6]))
        else:
            self.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
        ack = await self.wait("COMMAND_ACK", lambda m: m.command == command, since=self.sent_at)
        return ack.result


async def flying(test, plane_kw=None, cfg_kw=None):
    """Run ``test(gcs, plane, swarm)`` against one ArduPlane flying east at 22 m/s."""
    loop = asyncio.get_running_loop()
    cfg = ArduPlaneSim(**(cfg_kw or {}))
    wind = Wind(1, 0.0, 0.0, 0.0, 3.0, None)
    swarm = Swarm([], 0.02)
    transport, gcs = await loop.create_datagram_endpoint(lambda: Gcs(swarm),
                                                         local_addr=("127.0.0.1", 0))
    plane = ArduPlane(1, (0.0, 0.0, 0.0), 22.0, HOME, wind, cfg,
                      remote=transport.get_extra_info("sockname"), **(plane_kw or {}))
    swarm.drones.append(plane)
    stop = asyncio.Event()
    task = asyncio.create_task(swarm.run(("127.0.0.1", 9), 1e6, SPEEDUP, stop))
    try:
        await gcs.wait("HEARTBEAT")
        await test(gcs, plane, swarm)
    finally:
        stop.set()
        await task
        transport.close()


def run(test, **kw):
    asyncio.run(flying(test, **kw))


async def fly_for(swarm, seconds):
    end = swarm.t_s + seconds
    while swarm.t_s < end:
        await asyncio.sleep(0.005)


def roll_target(roll_deg: float, mask: int = 0b11000110):
    from airborne.stock.mapping import quaternion

    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, quaternion(math.radians(roll_deg)),
                                                 0, 0, 0, 0)


def test_it_says_what_it_is_and_streams_only_what_is_asked():
    async def t(gcs, plane, swarm):
        hb = await gcs.wait("HEARTBEAT")
        assert (hb.type, hb.autopilot, hb.custom_mode) == (
            M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.PLANE_MODE_FLY_BY_WIRE_A)
        assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        await fly_for(swarm, 1.0)
        assert not any(m.get_type() == "GLOBAL_POSITION_INT" for _, m in gcs.got)
        assert await gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL,
                                 M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 50_000) == \
            M.MAV_RESULT_ACCEPTED
        start = swarm.t_s
        await fly_for(swarm, 2.0)
        n = sum(1 for t_s, m in gcs.got if m.get_type() == "GLOBAL_POSITION_INT" and t_s > start)
        assert 36 <= n <= 44  # 20 Hz
        fix = gcs.got[-1][1] if gcs.got[-1][1].get_type() == "GLOBAL_POSITION_INT" else \
            await gcs.wait("GLOBAL_POSITION_INT")
        assert fix.relative_alt == pytest.approx(100_000, abs=50) and fix.vy > 2100  # east
    run(t)


def test_modes_change_by_command_and_refuse_what_does_not_exist():
    async def t(gcs, plane, swarm):
        assert await gcs.command(M.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 90, 5) == \
            M.MAV_RESULT_FAILED  # outside GUIDED
        assert await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, M.PLANE_MODE_GUIDED) == \
            M.MAV_RESULT_ACCEPTED
        hb = await gcs.wait("HEARTBEAT", lambda m: m.custom_mode == M.PLANE_MODE_GUIDED)
        assert hb.base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED
        assert await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 9) == M.MAV_RESULT_FAILED
        assert await gcs.command(M.MAV_CMD_DO_SET_MODE, 0, M.PLANE_MODE_RTL) == \
            M.MAV_RESULT_FAILED  # without the custom-mode flag
        gcs.send(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                            M.PLANE_MODE_LOITER))
        await gcs.wait("HEARTBEAT", lambda m: m.custom_mode == M.PLANE_MODE_LOITER)
        assert await gcs.command(M.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, 37.001e7, -3.5e7,
                                 100) == M.MAV_RESULT_UNSUPPORTED  # COMMAND_LONG: refused
        assert await gcs.command(M.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, 37.001e7, -3.5e7, 100,
                                 as_int=True) == M.MAV_RESULT_ACCEPTED
        assert plane.mode == M.PLANE_MODE_GUIDED
        assert plane.loiter_centre[1] == pytest.approx(111.0, abs=1.0)  # 0.001 deg north
    run(t)


def test_a_roll_target_is_flown_clamped_and_times_out_after_3_s_into_loitering():
    async def t(gcs, plane, swarm):
        await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, M.PLANE_MODE_GUIDED)
        for _ in range(60):  # 20 Hz for 3 s, left bank of 25 deg
            gcs.send(roll_target(-25.0))
            await fly_for(swarm, 0.05)
        assert math.degrees(plane.phi) == pytest.approx(-25.0, abs=0.5)
        assert plane.v == pytest.approx(22.0, abs=1.0)  # the attitude bit kept: speed held
        for _ in range(20):
            gcs.send(roll_target(-70.0))  # beyond ROLL_LIMIT_DEG 45
            await fly_for(swarm, 0.05)
        assert math.degrees(plane.phi) == pytest.approx(-45.0, abs=1.0)
        await fly_for(swarm, 2.5)
        assert math.degrees(plane.phi) == pytest.approx(-45.0, abs=1.0)  # 2.5 s: still held
        await fly_for(swarm, 40.0)  # past 3 s: back to loitering where GUIDED was entered
        cx, cy = plane.loiter_centre
        # WP_LOITER_RAD 60 m, or the tightest circle 45 deg of bank turns at 0.7 efficiency
        # and the cruise speed the airspeed loop holds (70.5 m at 22 m/s)
        tightest_m = plane.v ** 2 / (0.7 * 9.80665 * math.tan(math.radians(45.0)))
        assert plane.v == pytest.approx(22.0, abs=0.5)  # the speed the bank bled, regained
        assert math.hypot(plane.px - cx, plane.py - cy) == pytest.approx(
            max(60.0, tightest_m), abs=15.0)
        assert plane.phi > 0  # ArduPlane loiters clockwise: right bank
    run(t)


def test_the_airspeed_loop_holds_cruise_on_a_biased_sensor_and_wins_back_a_turns_bleed():
    """TECS-like: the plane holds AIRSPEED_CRUISE *indicated*, so with a sensor bias of
    +0.4 m/s it flies 22.4 m/s and says 22.0 in VFR_HUD; a sustained 35 deg bank bleeds speed
    (load factor), which the throttle integrator wins back within TECS_TIME_CONST-ish."""
    async def t(gcs, plane, swarm):
        await gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, 250000)
        await fly_for(swarm, 20.0)
        assert plane.v == pytest.approx(22.4, abs=0.02)
        hud = await gcs.wait("VFR_HUD")
        assert hud.airspeed == pytest.approx(22.0, abs=0.02)
        await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, M.PLANE_MODE_GUIDED)
        lowest, speeds = plane.v, []
        for _ in range(600):  # 30 s at 20 Hz of a 35 deg bank
            gcs.send(roll_target(35.0))
            await fly_for(swarm, 0.05)
            lowest = min(lowest, plane.v)
            speeds.append(plane.v)
        assert lowest < 22.4 - 0.4  # the bank bled it (a first-order loop would hold it there)
        assert speeds[-1] == pytest.approx(22.4, abs=0.1)  # and it is regained
    run(t, plane_kw={"airspeed_bias_mps": 0.4})


def test_a_roll_only_target_without_the_attitude_bit_forces_pitch_and_slows_the_plane():
    async def t(gcs, plane, swarm):
        await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, M.PLANE_MODE_GUIDED)
        for _ in range(200):
            gcs.send(roll_target(10.0, mask=0b01000110))
            await fly_for(swarm, 0.05)
        assert plane.v < 13.0 and math.degrees(plane.phi) == pytest.approx(10.0, abs=0.5)
    run(t)


def test_guided_change_heading_turns_120_deg_and_a_mode_change_clears_it():
    async def t(gcs, plane, swarm):
        await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, M.PLANE_MODE_GUIDED)
        assert await gcs.command(M.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 210.0, 9.0) == \
            M.MAV_RESULT_ACCEPTED  # from 90 (east) to 210: 120 deg right
        await fly_for(swarm, 10.0)
        assert 150.0 < math.degrees(plane.course_rad()) % 360 < 209.0  # turning, right way
        await fly_for(swarm, 15.0)  # P-only: slower than the real plane's ~10 s (README)
        assert math.degrees(plane.course_rad()) % 360 == pytest.approx(210.0, abs=1.0)
        assert await gcs.command(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 40.0) == \
            M.MAV_RESULT_FAILED  # beyond AIRSPEED_MAX
        assert await gcs.command(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 26.0) == \
            M.MAV_RESULT_ACCEPTED
        await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, M.PLANE_MODE_GUIDED)  # GUIDED -> GUIDED
        assert plane.heading_target is not None and plane.speed_target == 26.0
        await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, M.PLANE_MODE_LOITER)
        await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, M.PLANE_MODE_GUIDED)
        assert plane.heading_target is None and plane.speed_target is None
    run(t)


def test_arming_rules_and_parameters():
    async def t(gcs, plane, swarm):
        assert await gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_FAILED
        text = await gcs.wait("STATUSTEXT", since=gcs.sent_at)
        assert "Disarm refused" in text.text and plane.armed
        assert await gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == \
            M.MAV_RESULT_ACCEPTED
        assert await gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
        assert "PreArm" in (await gcs.wait("STATUSTEXT", since=gcs.sent_at)).text  # < 15 s
        await fly_for(swarm, 15.0 - swarm.t_s)
        assert await gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        gcs.send(M.MAVLink_param_set_message(1, 1, b"ROLL_LIMIT_DEG", 30.0,
                                             M.MAV_PARAM_TYPE_REAL32))
        pv = await gcs.wait("PARAM_VALUE", lambda m: m.param_id == "ROLL_LIMIT_DEG")
        assert pv.param_value == 30.0
        await gcs.command(M.MAV_CMD_DO_SET_MODE, 1, M.PLANE_MODE_GUIDED)
        for _ in range(40):
            gcs.send(roll_target(40.0))
            await fly_for(swarm, 0.05)
        assert math.degrees(plane.phi) == pytest.approx(30.0, abs=1.0)
        gcs.send(M.MAVLink_param_request_list_message(1, 1))
        await fly_for(swarm, 0.5)
        names = {m.param_id for _, m in gcs.got if m.get_type() == "PARAM_VALUE"}
        assert {"ROLL_LIMIT_DEG", "AIRSPEED_CRUISE", "GUIDED_P", "WP_LOITER_RAD"} <= names
    run(t)
