"""Ground-side monitor: the formation as the station sees it from standard telemetry alone.

From each drone's GLOBAL_POSITION_INT (geodetic -> local ENU around the config's home with
pymap3d, the inverse of what the drone did), the station computes with ``guidance`` itself:
its path parameter x [m], level-set error phi [m] and its own x_bar [m] over the law's window
in that drone's clock (time_boot_ms). None of it uses what the drone claims in
FORMATION_STATUS, so a drone whose agent misbehaves is seen for what it does.

Edge error = x_bar_i - x_bar_j, each extrapolated to now at its rate from when it arrived
(a drone's clock is never compared with another's). Formation state:

- ``waiting``: a drone of the config has no position yet, or is lost;
- ``capturing``: some |phi| beyond the oscillation envelope (A_max + ``capture_m``), or a
  window not full yet;
- ``converged``: every edge error below ``converged_m``;
- ``converging``: the largest edge error fell by at least ``progress`` over ``stall_s``;
- ``stalled``: it did not (paths captured, windows full, not converged).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import pymap3d

from formation.config import FormationConfig
from guidance.averaging import MovingAverage
from guidance.pathset import PathSet


@dataclass
class GroundTrack:
    paths: PathSet
    average: MovingAverage
    x: np.ndarray | None = None
    x_m: float = float("nan")
    phi_m: float = float("nan")
    x_bar_m: float = float("nan")
    x_bar_dot_mps: float = 0.0
    east_m: float = 0.0  # local ENU position of the last fix
    north_m: float = 0.0
    course_rad: float = 0.0  # ENU angle of the ground velocity (from east, counter-clockwise)
    t_s: float = 0.0  # drone clock of the last fix
    wall_s: float = 0.0
    rate: float = 1.0  # drone s per wall s (from the fleet)


class GroundMonitor:
    def __init__(self, cfg: FormationConfig, capture_m: float = 5.0, converged_m: float = 1.0,
                 stall_s: float = 20.0, progress: float = 0.1) -> None:
        self.cfg = cfg
        self.home = (cfg.home.lat_deg, cfg.home.lon_deg, cfg.home.alt_m)
        g = cfg.gains.gains()
        window = g.window_periods * g.period_s
        self.tracks = {d.id: GroundTrack(PathSet([d.path.spec()]), MovingAverage(1, window))
                       for d in cfg.drones}
        ids = cfg.ids
        self.edges = [(ids[a], ids[b]) for a, b in cfg.edge_indices()]
        self.envelope_m = g.amplitude_cap + capture_m
        self.capture_m, self.converged_m = capture_m, converged_m
        self.stall_s, self.progress = stall_s, progress
        self.state = "waiting"
        # (median drone time s, new state), from the first time every drone is seen
        self.transitions: list[tuple[float, str]] = []
        self.edge_error_m: dict[tuple[int, int], float] = {}
        self._gaps: deque[tuple[float, float]] = deque()  # (drone time s, max gap m)
        self._pending: list[tuple] = []  # fixes not yet processed

    def on_position(self, sysid: int, time_boot_ms: int, lat_deg: float, lon_deg: float,
                    now_wall_s: float, clock_rate: float = 1.0,
                    course_rad: float = 0.0) -> None:
        """Queue a fix; ``flush`` converts the queue in one vectorised pymap3d call."""
        if sysid in self.tracks:
            self._pending.append((sysid, time_boot_ms / 1000.0, lat_deg, lon_deg, now_wall_s,
                                  clock_rate, course_rad))

    def flush(self) -> None:
        """Process the queued fixes (the station calls this every relay tick)."""
        if not self._pending:
            return
        pending, self._pending = self._pending, []
        lat = np.array([p[2] for p in pending])
        lon = np.array([p[3] for p in pending])
        east, north, _ = pymap3d.geodetic2enu(lat, lon, np.full(lat.size, self.home[2]),
                                              *self.home)
        for (sysid, t_s, _, _, wall_s, rate, course), e, n in zip(
                pending, np.atleast_1d(east), np.atleast_1d(north), strict=True):
            tr = self.tracks[sysid]
            if t_s < tr.t_s:  # the drone rebooted: its window restarts
                tr.average = MovingAverage(1, tr.average.window_s)
                tr.x = None
            px, py = np.array([float(e)]), np.array([float(n)])
            tr.x = tr.paths.parameter(px, py, tr.x)
            ev = tr.paths.evaluate(px, py)
            x_bar, x_bar_dot = tr.average.update(t_s, tr.x)
            tr.x_m, tr.phi_m = float(tr.x[0]), float(ev.phi[0])
            tr.x_bar_m, tr.x_bar_dot_mps = float(x_bar[0]), float(x_bar_dot[0])
            tr.t_s, tr.wall_s, tr.rate = t_s, wall_s, rate
            tr.east_m, tr.north_m, tr.course_rad = float(e), float(n), course

    def update(self, now_wall_s: float, present: set[int]) -> str:
        """Edge errors and state now; ``present``: sysids seen and not lost."""
        self.flush()
        ids = self.cfg.ids
        if any(i not in present or self.tracks[i].wall_s == 0.0 for i in ids):
            self.state, self.edge_error_m = "waiting", {}
            return self.state
        x = {}
        for i in ids:
            tr = self.tracks[i]
            x[i] = tr.x_bar_m + tr.x_bar_dot_mps * (now_wall_s - tr.wall_s) * tr.rate
        self.edge_error_m = {(i, j): x[i] - x[j] for i, j in self.edges}
        gap = max((abs(v) for v in self.edge_error_m.values()), default=0.0)
        t = float(np.median([self.tracks[i].t_s for i in ids]))
        self._gaps.append((t, gap))
        while self._gaps and self._gaps[0][0] < t - self.stall_s:
            self._gaps.popleft()
        captured = all(abs(self.tracks[i].phi_m) <= self.envelope_m
                       and self.tracks[i].average.full for i in ids)
        if not captured:
            self.state = "capturing"
        elif gap < self.converged_m:
            self.state = "converged"
        else:
            t0, g0 = self._gaps[0]
            long_enough = t - t0 >= 0.9 * self.stall_s
            falling = gap <= (1.0 - self.progress) * g0
            self.state = "stalled" if long_enough and not falling else "converging"
        if not self.transitions or self.transitions[-1][1] != self.state:
            self.transitions.append((t, self.state))
        return self.state

    def max_gap_m(self) -> float | None:
        return max((abs(v) for v in self.edge_error_m.values()), default=None)
