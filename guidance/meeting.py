r"""The ``meeting`` law: every drone flies the physical bound's own plan to one meeting point.

Symbols: ``y`` [m] a drone's lag-free average, x_bar + x_bar_dot T_w / 2 (``T_w`` [s] the
averaging window: x_bar lags x by half of it); ``top`` / ``cap`` [m/s] the achieved average
path speed at amplitude 0 / at the amplitude cap; ``F`` / ``R`` [m] the frontmost / rearmost
``y``; ``tau`` [s] time left to the meeting; ``lo`` / ``hi`` [m] the nearest / farthest point
every drone can reach in ``tau``; ``V_min`` [m/s] the slowest top speed; ``H`` [s]
``horizon_s``; ``u`` [m/s] the achieved average speed asked of a drone.

``sim.bounds`` reads a formation's physical bound off the plant: the pair (i ahead of k) that
needs longest to close at its extremes, D_ik / (top_k - cap_i). This law flies that plan,
recomputed every tick (``benchmarks/bound_oracle.py`` measured it centralised)::

    tau_j = max((F - y_j) / (top_j - cap_F), (y_j - R) / (top_R - cap_j))   own time to meet
    tau   = max(H, max_j tau_j)
    lo    = max_j (y_j + cap_j tau),    hi = min_j (y_j + top_j tau)
    meet  = clip(R' + V_min tau, lo, hi)
    u_j   = clip((meet - y_j) / tau, cap_j, top_j)

with R' = R while apart and, once max_j tau_j <= H, R' = R - T_w / 2 (rate_R - V_min): the
rear's x_bar extrapolated at the pack's speed rather than its own measured rate.

While the formation is apart, the pair that binds flies at its extremes and every other drone
arrives at the same point at the same time, so no fast drone from behind overtakes a slow one
ahead (what costs the ``rearmost`` law up to 2x the bound: ``guidance.consensus``). Within
``H`` of meeting it is a proportional law of slope 1 / H about the rear moving at the slowest
drone's top speed, the fastest the formation can hold together. Measured on wind_mismatch_8
(seeds 0-9, README "Formation holding"), the tail's reference decides the residual:

- the pack's middle (F + R) / 2, on the extremes' own rates: a limit cycle of 0.25-0.46 m RMS
  after converging (the extremes change hands, and their measured rates ripple);
- the same at V_min once met: 0.20-0.31 m; the rear at V_min (this law): 0.21-0.29 m;
- handing the met formation to the ``rearmost`` law: 0.15-0.29 m, but its reference is the
  rear's top speed, which drew the pack away from the slowest drone again (seed 7: 1.58x the
  bound, against 1.35x), and handed over at 0.5 s to meet instead of 1 s, 1.83x on seed 2.

Only the pairs with the front or the rear drone enter tau: centralised against every pair
(seeds 1, 5, 7, 8, H = 15 s) the times were the same or shorter.

Distributed: F (with cap_F and its rate), R (with top_R and its rate), V_min, tau, lo and hi
(each with its rate) are each a max or a min over the drones, propagated over the graph as the
``rearmost`` law's estimate is: each drone takes the extreme of its own value and its
neighbours' copies, with split horizon (a copy taken from itself is ignored); tau copies age at
1 s/s, and F, R, lo and hi copies are advanced at their rate by their age (one tick in the
batch simulator; relayed, ``plan_age``). A drone's lo moves at
x_bar_dot - cap d tau / dt: it stays put while tau counts down (the plan being flown), and moves
with the drone once tau is held at H. Relayed at 5 Hz, 0.2 s late, lo and hi copies left where
they were sent sat up to u x 0.4 s = 3 m behind within H, and the pack, each drone's meeting
point clipped to a different stale hi, never came within 1 m (wind_mismatch_8, seed 0).
With the rates the batch's residual moved (seed 4: 0.29 -> 0.30 m at H = 13 s); H = 14 s,
the default, keeps 1.46x the bound and 0.25 m at worst over seeds 0-9 (README).

Speeds: the plan needs each drone's speed curve, the achieved speed at each model speed asked
of the amplitude law (``curves``), before the approach: measured against a centralised plan,
the speed factor rho alone (``guidance.adaptation``, learned in flight) gave up to 2x the bound
and the wind triangle's curve 2.2x. ``sim.calibration`` flies each drone alone for its curve.
u is asked through the curve for the first ``curve_s`` seconds and as u / rho afterwards
(rho has then been measured at the amplitude flown, which the curve, flown alone, misses by a
few cm/s: the rearmost law asked through the curve alone kept a steady gap of 1.6 m). A curve
measured wrong is caught where it matters most, at the top: a drone that has flown at
amplitude 0 for ``TOP_HELD_S`` knows its top exactly (rho v), and takes it where it reads
``TOP_WRONG_MPS`` below the curve's. On paper_flight_2, whose curves are flown in 0.8 m/s
gusts, the slowest drone's top read a few tenths high and left steady gaps of up to 7 m
(``horizon_s`` x the error); corrected, 0.08-0.26 m. Taken at once instead of after 10 s at
A = 0, rho's lag after a change of amplitude moved seed 7 of wind_mismatch_8 to 0.32 m RMS.

Relayed over MAVLink in FORMATION_STATUS.plan / FORMATION_NEIGHBOR.plan (``wire.messages``):
an agent advances each copy by its age as it does the ``rearmost`` estimate (``plan_age``),
and needs its drone's speed curve before it engages (``airborne.agent``).
"""

from __future__ import annotations

import numpy as np

from guidance.graph import EdgeLayout

# the estimates each drone keeps and relays, one column each (``est``, ``via``)
F, CAP_F, RATE_F, R, TOP_R, RATE_R, V_MIN, TAU, LO, RATE_LO, HI, RATE_HI = range(12)
COLUMNS = 12
POSITIONS = (F, R, LO, HI)  # the columns that are points in x [m] (the others are rates, s)
TAU_MAX_S = 3600.0  # a pair that cannot close (top <= cap) reads this long
TOP_HELD_S = 10.0  # at amplitude 0 this long, a drone's rho v is its top speed [s]
TOP_WRONG_MPS = 0.1  # ... which replaces the curve's once this much lower [m/s]


class MeetingConsensus:
    """The ``meeting`` law (module docstring) for the drones of ``layout``."""

    name = "meeting"

    def __init__(self, layout: EdgeLayout, v: float, floor: float, horizon_s: float,
                 curve_s: float, lag_s: float) -> None:
        if not horizon_s > 0:
            raise ValueError(f"meeting law: horizon_s must be > 0 s, got {horizon_s}")
        n = layout.n
        self.layout, self.v, self.floor = layout, v, floor
        self.horizon_s, self.curve_s, self.lag_s = horizon_s, curve_s, lag_s
        self.curves: tuple[np.ndarray, np.ndarray] | None = None
        self.est = np.full((n, COLUMNS), np.nan)  # this tick's estimates (NaN: none yet)
        self.via = np.full((n, COLUMNS), -1)  # entry each was taken from (-1: own)
        self.meet = np.zeros(n)  # each drone's meeting point [m]
        self.tau = np.zeros(n)  # ... and time left to it [s]
        self.e = np.zeros(n)  # own distance ahead of the rear estimate [m]
        self.elapsed_s = 0.0
        self.asked = np.full(n, v)  # the model speed asked last tick [m/s]
        self.top: np.ndarray | None = None  # top speeds in use [m/s] (the curve's at first)
        self._held = np.zeros(n)  # time asked v without a break [s]

    def set_curves(self, model_mps: np.ndarray, achieved_mps: np.ndarray) -> None:
        """Each drone's speed curve: ``achieved_mps`` (K, N) flown at the model speeds
        ``model_mps`` (K,) or (K, N), increasing, floor to v. Made non-decreasing in the
        model speed."""
        achieved = np.maximum.accumulate(np.asarray(achieved_mps, float), axis=0)
        shape = (achieved.shape[0], self.layout.n)
        model = np.broadcast_to(np.asarray(model_mps, float).reshape(shape[0], -1), shape)
        if achieved.shape != shape or shape[0] < 2 or np.any(np.diff(model, axis=0) <= 0):
            raise ValueError(f"meeting law: speed curves of shape {achieved.shape} for "
                             f"{self.layout.n} drones at {np.shape(model_mps)} model speeds "
                             "(two or more, increasing)")
        self.curves = (model, achieved)

    def desired(self, x_bar, x_bar_dot, nb, dt_s: float,
                rho: np.ndarray | None = None) -> np.ndarray:
        """x_bar_dot_d [m/s] per drone (the model speed asked of the amplitude law). ``nb``
        carries the neighbours' ``plan`` estimates (E, COLUMNS) and ``plan_echo``."""
        if self.curves is None:
            raise ValueError("meeting law: no speed curves (sim.calibration flies them)")
        if nb.plan is None:
            raise ValueError("meeting law: no neighbour plan estimates given "
                             "(NeighbourValues.plan)")
        model, achieved = self.curves
        top, cap = self._top_speed(rho, dt_s), achieved[0]
        self.elapsed_s += dt_s
        y = x_bar + x_bar_dot * self.lag_s
        rate = x_bar_dot
        cand, ok = nb.plan.copy(), ~nb.plan_echo
        if nb.fresh is not None:
            ok &= nb.fresh[:, None]
        # copies of F and R advanced to now at their rate; tau's aged (relayed: by their age)
        age = dt_s if nb.plan_age is None else nb.plan_age
        for col, rate_col in ((F, RATE_F), (R, RATE_R), (LO, RATE_LO), (HI, RATE_HI)):
            cand[:, col] += cand[:, rate_col] * age
        cand[:, TAU] -= age
        est = self.est
        own_f = np.column_stack([y, cap, rate])
        self._take(-y, own_f, -cand[:, F], cand[:, [F, CAP_F, RATE_F]], ok[:, F], F)
        own_r = np.column_stack([y, top, rate])
        self._take(y, own_r, cand[:, R], cand[:, [R, TOP_R, RATE_R]], ok[:, R], R)
        self._take(top, top[:, None], cand[:, V_MIN], cand[:, [V_MIN]], ok[:, V_MIN], V_MIN)
        f, cap_f, r, top_r = est[:, F], est[:, CAP_F], est[:, R], est[:, TOP_R]
        own_tau = np.maximum(_time(f - y, top - cap_f), _time(y - r, top_r - cap))
        self._take(-own_tau, own_tau[:, None], -cand[:, TAU], cand[:, [TAU]], ok[:, TAU], TAU)
        raw = est[:, TAU]  # the time to meet at the extremes [s]
        tau = np.maximum(raw, self.horizon_s)
        lo, hi = y + cap * tau, y + top * tau
        # ... and their rates: x_bar_dot, less the speed times tau's countdown while apart
        counting = raw > self.horizon_s
        own_lo = np.column_stack([lo, rate - np.where(counting, cap, 0.0)])
        own_hi = np.column_stack([hi, rate - np.where(counting, top, 0.0)])
        self._take(-lo, own_lo, -cand[:, LO], cand[:, [LO, RATE_LO]], ok[:, LO], LO)
        self._take(hi, own_hi, cand[:, HI], cand[:, [HI, RATE_HI]], ok[:, HI], HI)
        # the rear's lag-free average; once met, extrapolated at the pack's speed, not its own
        rear = np.where(raw <= self.horizon_s, r + self.lag_s * (est[:, V_MIN] - est[:, RATE_R]),
                        r)
        centre = rear + est[:, V_MIN] * tau
        self.meet[:] = np.minimum(np.maximum(centre, est[:, LO]), est[:, HI])
        self.tau[:] = tau
        self.e[:] = y - r
        u = np.clip((self.meet - y) / tau, cap, top)
        if rho is not None and self.elapsed_s >= self.curve_s:
            asked = u / rho
        else:
            asked = model_speed(u, model, achieved)
        self.asked = np.minimum(np.maximum(asked, self.floor), self.v)
        return self.asked

    def _top_speed(self, rho, dt_s: float) -> np.ndarray:
        """Each drone's top speed [m/s]: its curve's, or rho v where the drone has flown at
        amplitude 0 for ``TOP_HELD_S`` after ``curve_s`` and rho v reads ``TOP_WRONG_MPS``
        lower (the curve was measured wrong, e.g. in gusts; rho's own lag is over by then)."""
        if self.top is None:
            self.top = self.curves[1][-1].copy()
        if rho is None or self.elapsed_s < self.curve_s:
            return self.top
        self._held = np.where(self.asked >= self.v - 1e-9, self._held + dt_s, 0.0)
        wrong = (self._held >= TOP_HELD_S) & (rho * self.v < self.curves[1][-1] - TOP_WRONG_MPS)
        self.top = np.where(wrong, rho * self.v, self.top)
        return self.top

    def _take(self, own_key, own, cand_key, cand, ok, col: int) -> None:
        """Columns ``col``.. of ``est`` (and ``via``): each drone's own row of ``own``
        (N, m), or the usable (``ok``) neighbour copy of ``cand`` (E, m) whose key is least
        where it is below the drone's own key (the caller negates keys for a maximum)."""
        key = np.where(ok & np.isfinite(cand_key), cand_key, np.inf)
        best, pick = self.layout.neighbour_argmin(key)  # inf, and entry 0, with none usable
        take = best < own_key
        rows = cand[pick] if cand.size else own
        self.est[:, col:col + own.shape[1]] = np.where(take[:, None], rows, own)
        self.via[:, col:col + own.shape[1]] = np.where(take, pick, -1)[:, None]


def model_speed(u_mps: np.ndarray, model_mps: np.ndarray, achieved_mps: np.ndarray):
    """The model speed [m/s] at which each drone's curve (``achieved_mps`` (K, N),
    non-decreasing, at ``model_mps`` (K, N)) gives ``u_mps`` (N,): linear between points,
    the least model speed on a flat stretch, and clamped to the curve's ends."""
    k = model_mps.shape[0]
    cols = np.arange(u_mps.size)
    idx = np.clip((achieved_mps < u_mps).sum(axis=0) - 1, 0, k - 2)
    a0, a1 = achieved_mps[idx, cols], achieved_mps[idx + 1, cols]
    span = a1 - a0
    frac = np.clip(np.where(span > 0, (u_mps - a0) / np.where(span > 0, span, 1.0), 0.0), 0, 1)
    m0, m1 = model_mps[idx, cols], model_mps[idx + 1, cols]
    # a drone's top speed is asked as v (amplitude 0), also where its curve ends flat
    return np.where(u_mps >= achieved_mps[-1], model_mps[-1], m0 + frac * (m1 - m0))


def _time(distance_m: np.ndarray, closing_mps: np.ndarray) -> np.ndarray:
    """Time to close ``distance_m`` at ``closing_mps`` [s]: 0 when already met,
    ``TAU_MAX_S`` when it cannot close."""
    ok = closing_mps > 0
    t = np.where(ok, np.maximum(distance_m, 0.0) / np.where(ok, closing_mps, 1.0), TAU_MAX_S)
    return np.where(distance_m > 0, np.minimum(t, TAU_MAX_S), 0.0)
