"""What the dashboard's plots open with: the formation's last ``HISTORY_S`` of station time,
one sample a second, in flight seconds.

Flight time is the drones' time as the formation flies it, summed round by round from the
station's start: the median over the live drones of how far each one's own clock advanced
since the round before (``Vehicle.compare_clock``, as estimated from its stamps; never back).
One axis for every drone, whose boot clocks differ, in drone seconds on a simulation run
faster than real time. It used to be the station's seconds times the fleet's clock rate, which
is averaged since the first stamp: under ``stress-ng --cpu 2`` a swarm whose speed the load
changes then read 10.1 flight seconds where drone 1's clock advanced 14.2. Before any drone
is heard, or with none advancing, the clock rate stands in (1 for real aircraft).
"""

from __future__ import annotations

import statistics
from collections import deque

HISTORY_S = 600.0  # station s of samples kept: the plots open with the last 10 minutes
SAMPLE_S = 1.0  # station s between samples


class History:
    """Decimated samples of the plotted values: edge errors and, per drone, x_bar_dot,
    x_bar_dot_d, amplitude and ground speed."""

    def __init__(self) -> None:
        self.flight_s = 0.0
        self.samples: deque[dict] = deque()
        self._last_now: float | None = None
        self._next_s: float | None = None
        # each drone's clock at the last round [drone s], and its clock's restarts then
        self._clock_s: dict[int, tuple[float, int]] = {}

    def update(self, station, now_s: float) -> None:
        """Advance flight time to station time ``now_s``; sample once a ``SAMPLE_S``."""
        if self._last_now is not None and now_s > self._last_now:
            advances = []
            for v in station.vehicles.values():
                if v.lost or v.status is None or not v.compare_clock.known:
                    continue
                t, restarts = v.compare_clock.now(now_s), v.compare_clock.restarts
                before, seen = self._clock_s.get(v.sysid, (None, restarts))
                if before is None or seen != restarts:  # new, or it rebooted: from here on
                    self._clock_s[v.sysid] = (t, restarts)
                    continue
                advances.append(max(t - before, 0.0))
                self._clock_s[v.sysid] = (max(t, before), restarts)
            self.flight_s += (statistics.median(advances) if advances
                              else station.fleet_clock_rate() * (now_s - self._last_now))
        self._last_now = now_s
        if self._next_s is not None and now_s < self._next_s:
            return
        self._next_s = now_s + SAMPLE_S
        drones = {}
        for v in station.vehicles.values():
            s = v.status
            if v.lost or s is None:
                continue
            drones[str(v.sysid)] = {"x_bar_dot_mps": s.x_bar_dot_mps,
                                    "x_bar_dot_d_mps": s.x_bar_dot_d_mps,
                                    "amplitude_m": s.amplitude_m,
                                    "groundspeed_mps": v.telemetry.get("groundspeed_mps")}
        self.samples.append({
            "station_s": now_s, "flight_s": self.flight_s,
            "edges": {f"{a}-{b}": station.monitor.edge_error_m.get((a, b))
                      for a, b in station.edges},
            "drones": drones})
        while self.samples and self.samples[0]["station_s"] < now_s - HISTORY_S:
            self.samples.popleft()

    def export(self) -> dict:
        return {"flight_s": self.flight_s,
                "samples": [{k: v for k, v in s.items() if k != "station_s"}
                            for s in self.samples]}
