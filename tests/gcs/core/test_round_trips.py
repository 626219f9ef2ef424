"""The station's TIMESYNC round trips measure the link, not the station's own work.

Half the least round trip is what the relay adds as each drone's one-way transit. A drone
whose reader shares the station's loop (a stock agent hosted in the station, the tests' swarm)
reads a request only once the station waits; requests sent early in a turn and stamped with
that turn's start counted whatever the station did afterwards (the second's bookkeeping, a
relay round). On loopback under load that was 2.6-9 ms of round trip, and every relayed value
looked 1-4 ms younger per end: 0.06-0.28 m of steady gap on arduplane_3 at 4x.
"""

import asyncio
import time

from formation.config import load_config, parse_config
from gcs.core.station import Station
from tests import CONFIGS
from tests.gcs.flights import fly

CFG = CONFIGS / "default_8.yaml"
BUSY_S = 0.03  # wall seconds each relay round also takes (a large fleet's round)


class BusyStation(Station):
    """A station whose relay rounds take BUSY_S longer, the loop held all the while."""

    def relay_once(self, now_s: float) -> int:
        sent = super().relay_once(now_s)
        end = time.monotonic() + BUSY_S
        while time.monotonic() < end:
            pass
        return sent


def test_round_trips_leave_out_what_the_station_does_after_sending():
    data = load_config(CFG).model_dump(mode="json")  # two of its drones: a light swarm, so
    data["drones"], data["graph"]["edges"] = data["drones"][:2], [[1, 2]]  # each answers at once
    cfg = parse_config(data)
    station, _ = asyncio.run(fly(cfg, 12.0, 2.0, station_cls=BusyStation))
    trips = {i: sorted(v.rtt_s) for i, v in station.vehicles.items()}
    assert sorted(trips) == cfg.ids and all(len(t) >= 3 for t in trips.values()), trips
    # loopback and a drone that answers as it reads: well under a busy round (before: each
    # round trip held the round that followed the requests, >= BUSY_S)
    assert all(t[0] < BUSY_S / 4 for t in trips.values()), trips
    assert all(v.one_way_s < BUSY_S / 8 for v in station.vehicles.values())
