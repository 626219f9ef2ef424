"""End to end on loopback UDP: simulated drones, each a MAVLink vehicle, through the relay."""

import asyncio
from pathlib import Path

import pytest

from gcs.station import Station
from sim.config import load_config
from sim.simulator import Simulation
from sim.swarm import Swarm, build_drones

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


async def _fly(cfg, seed, duration_s, speedup):
    station = Station(cfg)
    addr = await station.start("127.0.0.1", 0)  # a free port on loopback
    stop = asyncio.Event()
    task = asyncio.create_task(station.run(stop))
    swarm = Swarm(build_drones(cfg, seed), cfg.sim.dt_s)
    try:
        await swarm.run(addr, duration_s, speedup)
    finally:
        stop.set()
        await task
        station.close()
    return station, swarm


def _converged(history, gap_m=1.0):
    bad = [t for t, g in history if g >= gap_m]
    return None if bad and bad[-1] == history[-1][0] else (bad[-1] if bad else history[0][0])


@pytest.fixture(scope="module")
def flight():
    cfg = load_config(CONFIGS / "default_8.yaml")
    return cfg, *asyncio.run(_fly(cfg, 0, 80.0, speedup=4.0))


def test_distributed_swarm_converges_like_the_batch_simulator(flight):
    cfg, station, _ = flight
    batch = Simulation(cfg, 0).run(80.0, log_every=10).converged_at()
    conv = _converged(station.gap_history)
    assert conv is not None
    assert conv == pytest.approx(batch, rel=0.15)
    assert station.max_gap_m() < 1.0


def test_station_sees_every_drone_on_its_own_address(flight):
    cfg, station, swarm = flight
    assert sorted(station.vehicles) == cfg.ids
    assert len({v.addr for v in station.vehicles.values()}) == len(cfg.ids)
    assert all(not v.other_addrs for v in station.vehicles.values())
    assert all(v.heartbeat_wall_s is not None for v in station.vehicles.values())
    assert station.fleet_clock_rate() == pytest.approx(4.0, rel=0.1)  # follows drone clocks
    assert swarm.errors == 0


def test_each_drone_hears_only_its_neighbours(flight):
    _, station, swarm = flight
    for drone in swarm.drones:
        assert set(drone.agent.heard) == set(drone.agent.neighbours)
        assert not drone.agent.stale
    # 5 Hz of drone time for 80 s over 7 edges, both directions
    assert station.relayed == pytest.approx(5 * 80 * 14, rel=0.1)
