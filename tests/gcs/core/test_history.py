"""Flight seconds follow the drones' own clocks, whatever the speedup does (``gcs.core.history``).

A swarm at 2x that a busy machine holds to 1.4x from 20 s on: the plots' axis must advance as
the drones' clocks do. Taken as the station's seconds times the clock rate averaged since the
first stamp (the old way), 40 s of station time read 75.7 flight seconds where the drones
flew 68 (the average never forgets the fast start); under stress-ng the dashboard test saw
10.1 against 14.2 (a slow start, the other way).
"""


import numpy as np

from formation.config import load_config
from gcs.core.fleet import Vehicle
from gcs.records.replay import replay_station
from tests import CONFIGS
from wire.messages import Flags, FormationStatus

CFG = CONFIGS / "delta_3.yaml"
V_MPS = 15.0


def _status(stamp_s: float):
    return FormationStatus(round(stamp_s * 1000), 0, V_MPS * stamp_s, V_MPS * stamp_s, V_MPS,
                           0.0, 0.0, 0.0, 0.0, V_MPS, flags=Flags.ENGAGED).to_message()


def _station():
    cfg = load_config(CFG)
    st = replay_station(cfg)
    for i in cfg.ids:
        st.fleet.vehicles[i] = Vehicle(i)
    return st


def _fly(st, rates, rng, start_wall_s=0.0):
    """Statuses every 0.1 drone s from each drone, booted at ``start_wall_s`` (0-40 ms of
    queueing), a history round every 0.1 wall s; ``rates`` is [(until wall s, drone s per
    wall s)]. Returns (the drones' clock advance [s], the wall time at the end [s])."""
    ids = sorted(st.fleet.vehicles)
    clock = dict.fromkeys(ids, 0.0)
    start = dict(clock)
    wall, dt = start_wall_s, 0.01
    next_round = wall
    for until, rate in rates:
        while wall < until:
            wall += dt
            for i in ids:
                before = clock[i]
                clock[i] += rate * dt
                if int(clock[i] / 0.1) > int(before / 0.1):
                    st._on_status(st.fleet.vehicles[i], _status(clock[i]),
                                  wall + rng.uniform(0.0, 0.040))
            if wall >= next_round:
                st.history.update(st, wall)
                next_round += 0.1
    return float(np.median([clock[i] - start[i] for i in ids])), wall


def test_flight_seconds_follow_a_swarm_that_slows_down():
    st = _station()
    flown, _ = _fly(st, [(20.0, 2.0), (40.0, 1.4)], np.random.default_rng(3))
    assert abs(flown - 68.0) < 0.1
    assert abs(st.history.flight_s - flown) < 0.01 * flown + 0.2, (st.history.flight_s, flown)


def test_a_rebooted_fleet_carries_the_flight_time_on():
    """Every drone restarts its clock (a new swarm): the axis neither goes back nor stalls."""
    st = _station()
    rng = np.random.default_rng(4)
    first, wall = _fly(st, [(10.0, 2.0)], rng)
    before = st.history.flight_s
    second, _ = _fly(st, [(wall + 10.0, 2.0)], rng, start_wall_s=wall)
    assert abs(before - first) < 0.5
    # the reboot costs at most the round that sees it and the first status after it
    assert abs(st.history.flight_s - before - second) < 1.0, (st.history.flight_s, before, second)
