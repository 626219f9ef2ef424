"""The paper's ground relay: for every graph edge (i, j), j's state to i alone.

Each FORMATION_NEIGHBOR carries j's last FORMATION_STATUS, how long the station held it
(``held_ms``: its age now in j's clock, estimated from j's least delayed recent arrivals,
so time a datagram waited in the station's socket counts) and i's clock now, as the station
reckons it the same way (``sent_time_us``): i measures the rest of the value's way in its own
clock, from that stamp to its arrival, whatever it waited for (this station's loop, a radio's
queue). The two reckonings each miss their drone's least uplink latency, so the sum is exact
for drones on alike links, and off by the difference otherwise. Not the wall clock: in one
loopback process (a swarm, or several SITLs on a loaded machine) the drones' clocks stall and
run on together, which their difference cancels and a conversion through the wall clock does
not. Measured (wind_mismatch_8 on the meeting law, eight drones and the station in one process
at 2x, 20 % loss, 200 ms late): ages 5 ms SD from the truth, against 50-90 ms SD and a 3-20 ms
bias with ``transit_ms``, and the formation then flies as the batch does.

``transit_ms`` stays for an agent that cannot use the stamp: j -> station plus station -> i,
each half the least of that drone's last 8 TIMESYNC round trips (``Vehicle.one_way_s``). Half a
round trip is exact for symmetric links; for asymmetric ones the *sum* is still exact when all
links share the same split (the usual case: one radio type), and off by half the difference in
asymmetry otherwise. It leaves out the station's own waits.

It goes out on i's primary route, within that link's byte budget; edges are served least
recently sent first (a queue in send order), so a budget-limited radio thins every edge alike
instead of starving the last ones. A start offset rotating by one a round did not: at ~1.6
messages a round for four edges, the rounds with room for a second message fell unevenly on the
four offsets, and over 3 s the edges got 14 / 15 / 16 / 17 relays, once 14 to 18; ordering by
the *round* last sent did no better (ties went by index: 14 / 14 / 17 / 18).

Lost, conflicting and unknown drones are neither relayed nor relayed to; a
disengaged drone is not relayed (``in_formation``), so in a tree the graph splits and each part
converges on its own.
"""

from __future__ import annotations

import time

from gcs.core.fleet import Fleet, Vehicle
from wire.messages import Flags, NeighborState


class Relay:
    def __init__(self, fleet: Fleet, edges: list[tuple[int, int]], sent: int = 0,
                 skipped: int = 0) -> None:
        self.fleet = fleet
        self.pairs = [p for a, b in edges for p in ((a, b), (b, a))]  # (user i, source j)
        self.sent = sent
        self.skipped = skipped  # over a link's budget
        self._sends = 0  # relays sent by this relay, in order
        self._last_sent = [0] * len(self.pairs)  # each pair's place in that order (0: never)

    @staticmethod
    def in_formation(v: Vehicle) -> bool:
        """Its agent says it is engaged: a disengaged drone (operator, another mode, a stock
        autopilot not in GUIDED) leaves the consensus, so its neighbours neither wait for it
        nor chase it; it still hears them, so its return is bumpless."""
        return v.status is not None and bool(v.status.flags & Flags.ENGAGED)

    @staticmethod
    def usable(v: Vehicle | None) -> bool:
        return (v is not None and v.in_config and not v.lost and v.conflict is None
                and v.routes != {})

    def once(self, now_s: float) -> int:
        """Send every edge's neighbour state once; returns how many went out."""
        vs = self.fleet.vehicles
        sent = 0
        for k in sorted(range(len(self.pairs)), key=self._last_sent.__getitem__):
            i, j = self.pairs[k]
            vi, vj = vs.get(i), vs.get(j)
            if not (self.usable(vi) and self.usable(vj)) or not self.in_formation(vj):
                continue
            route = vi.primary(now_s)
            transit_ms = round(vj.one_way_drone_ms + vi.one_way_drone_ms)
            t = time.monotonic()  # as it goes: a large fleet's round takes a while
            sent_us = max(round(vi.drone_now_s(t) * 1e6), 0) if vi.clock.known else 0
            ns = NeighborState.relaying(vj.status, i, j, vj.held_ms(t), transit_ms, sent_us)
            if route.link.send(ns.to_message(), route.key, budgeted=True, now_s=now_s):
                sent += 1
                vi.messages_out += 1
                self._sends += 1
                self._last_sent[k] = self._sends
            else:
                self.skipped += 1
        self.sent += sent
        return sent
