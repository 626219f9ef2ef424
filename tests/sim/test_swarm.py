"""Swarms that fly one world keep one time base, even when the loop cannot keep up.

The kill/rejoin flight (tests/gcs/core/test_relay_e2e.py) restarts one drone in a swarm of its
own while seven fly on in another. Each swarm used to keep its own wall-clock origin and slow
down on its own: under CPU load the one-drone swarm (one datagram a tick) kept pace while the
seven-drone swarm fell behind, and the two worlds slipped apart by up to 6 s of drone time (the
restarted drone flew as if its airspeed were off; one run in six failed). A shared ``Pace``
slows every swarm together.
"""

import asyncio
import time

from formation.config import load_config
from sim.swarm import Pace, Swarm, build_drones
from tests import CONFIGS
from wire import formation_dialect as mavlink
from wire.codec import Codec

CFG = load_config(CONFIGS / "default_8.yaml")
SPEEDUP = 8.0
LAG_WALL_S = 0.05


async def _burn(stop: asyncio.Event, busy_wall_s: float) -> None:
    """What a busy station does to the loop: long turns without yielding."""
    while not stop.is_set():
        end = time.monotonic() + busy_wall_s
        while time.monotonic() < end:
            pass
        await asyncio.sleep(0)


async def _fly(shared: bool):
    loop = asyncio.get_running_loop()
    sink, _ = await loop.create_datagram_endpoint(asyncio.DatagramProtocol,
                                                  local_addr=("127.0.0.1", 0))
    addr = sink.get_extra_info("sockname")
    many = Swarm(build_drones(CFG, 0, set(CFG.ids) - {3}), CFG.sim.dt_s)
    one = Swarm(build_drones(CFG, 0, {3}), CFG.sim.dt_s)
    pace = Pace(SPEEDUP) if shared else None
    stop = asyncio.Event()
    burner = asyncio.create_task(_burn(stop, 0.004))
    tasks = [asyncio.create_task(s.run(addr, 1e6, SPEEDUP, stop, LAG_WALL_S, pace))
             for s in (many, one)]
    while many.t_s == 0.0 or one.t_s == 0.0:  # both have joined and ticked
        await asyncio.sleep(0.01)
    offsets = []
    start = time.monotonic()
    while time.monotonic() - start < 4.0:
        await asyncio.sleep(0.05)
        offsets.append(many.joined_s + many.t_s - one.joined_s - one.t_s)
    stop.set()
    await asyncio.gather(burner, *tasks)
    sink.close()
    behind_s = (time.monotonic() - start) * SPEEDUP - max(many.t_s, one.t_s)
    return offsets, behind_s, pace


def test_swarms_on_one_pace_slow_down_together_and_never_slip_apart():
    offsets, behind_s, _ = asyncio.run(_fly(shared=True))
    assert behind_s > 2.0, behind_s  # the loop really could not keep up: the world slowed
    # in one world: never more than a tick apart either way (a sample falls between ticks)
    assert max(abs(o) for o in offsets) <= 2 * CFG.sim.dt_s + 1e-9, (min(offsets), max(offsets))


def test_swarms_each_on_its_own_time_base_slip_apart_under_the_same_load():
    """What the kill/rejoin flight did before the pace: the same load, no shared pace."""
    offsets, behind_s, _ = asyncio.run(_fly(shared=False))
    assert behind_s > 2.0, behind_s
    assert max(abs(o) for o in offsets) > 10 * CFG.sim.dt_s  # here ~4 s apart


def test_a_pace_refuses_a_swarm_of_another_speedup():
    async def main():
        try:
            await Swarm([], 0.01).run(("127.0.0.1", 9), 1.0, 2.0, pace=Pace(4.0))
        except ValueError as e:
            return str(e)
    assert "speedup 2.0 differs from the shared pace's 4.0" in asyncio.run(main())


def test_a_timesync_is_answered_with_the_clock_between_ticks():
    """A real autopilot reads its clock as it answers; the swarm answered with its last tick's
    time, up to a tick (20 ms of drone time) old, so a stock agent's round trips at 1x read no
    latency on a 10 ms link each way. Each answer now lies between the clock at the request's
    sending (less a tick, for a late ticker) and at the answer's arrival, and within a tick."""
    async def main():
        loop = asyncio.get_running_loop()
        replies: list[tuple[float, float, float]] = []  # (tc1 s, sent world s, received world s)
        sent: dict[int, float] = {}
        rx = Codec(255, 190)

        class Station(asyncio.DatagramProtocol):
            def datagram_received(self, data, addr):
                for msg in rx.decode(data):
                    if msg.get_type() == "TIMESYNC" and msg.ts1 in sent:
                        replies.append((msg.tc1 / 1e9, sent.pop(msg.ts1), clock()))

        sink, _ = await loop.create_datagram_endpoint(Station, local_addr=("127.0.0.1", 0))
        swarm = Swarm(build_drones(CFG, 0, {1}), CFG.sim.dt_s)
        stop = asyncio.Event()
        task = asyncio.create_task(swarm.run(sink.get_extra_info("sockname"), 1e6, 1.0, stop))
        while not swarm.radios or swarm.t_s == 0.0:
            await asyncio.sleep(0.01)

        def clock() -> float:  # the drones' clock from the pace, unclamped
            return swarm.pace.world_s(time.monotonic()) - swarm.joined_s

        tx = Codec(255, 190)
        drone = swarm.radios[0].transport.get_extra_info("sockname")
        for k in range(1, 41):
            sent[k] = clock()
            sink.sendto(tx.encode(mavlink.MAVLink_timesync_message(0, k)), drone)
            await asyncio.sleep(0.0137)  # never in step with the 20 ms ticks
        await asyncio.sleep(0.1)
        stop.set()
        await task
        sink.close()
        return replies

    replies = asyncio.run(main())
    dt = CFG.sim.dt_s
    assert len(replies) >= 35
    assert all(t0 - dt - 1e-6 <= tc1 <= t1 + 1e-6 for tc1, t0, t1 in replies), replies
    # between ticks: not every answer a whole number of ticks (the old answers all were)
    between = [tc1 for tc1, _, _ in replies if 1e-4 < (tc1 % dt) < dt - 1e-4]
    assert len(between) > len(replies) // 2, replies
