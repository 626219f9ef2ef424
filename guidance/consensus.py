r"""Consensus laws: from neighbours' relayed x_bar to each drone's desired average velocity.

Symbols: ``x_bar`` [m] one drone's window average, ``e`` [m] consensus input, ``v`` [m/s]
nominal speed, ``epsilon`` [m/s] the floor of x_bar_dot_d, ``slope`` [1/s] = d x_bar_dot_d / d e,
``x_bar_dot_d`` [m/s] desired average parametric velocity (``eq: dot_x_d``).

Every law is distributed: drone i sees only its own state and, for each neighbour entry of an
``EdgeLayout``, the value that neighbour relayed (extrapolated to now by the caller) and whether
it is fresh. Every law keeps epsilon <= x_bar_dot_d <= v (``xd_sat``).

``paper`` -- the published law with the flown sign (NOTES.md erratum 3)::

    e_i = sum_{j in N_i} (x_bar_i - x_bar_j)                 (x_consensus, sign as flown)
    x_bar_dot_d = v - k_u sat(e_i)                            (eq: dot_x_d)
    sat = semi_line(tau_l = 0, tau_h = (v - epsilon)/k_u, r)  (semi_line)

so x_bar_dot_d = v - min(slope max(e_i, 0), v - epsilon) with slope = k_u tau_h / r; k_u only
scales tau_h and cancels. The formation settles on its rearmost drone, which flies at v; the
time constant is set by the graph's slowest mode (72 s to 266 s for the paper's tree).

``rearmost`` -- this product's law. Each drone estimates the rearmost drone's x_bar by
min-propagation over the graph and closes its *own* gap to it, so convergence no longer waits on
the graph's eigenvalues::

    (m_i, mdot_i, age_i) = argmin over {(x_bar_i, x_bar_dot_i, 0)} and fresh neighbours'
                           (m_j, mdot_j, age_j), age_j < max_age, each advanced to now at
                           max(mdot_j, v)                     (``advance_estimate``)
    g_i = x_bar_i - m_i >= 0                                 (own gap to the rearmost)
    s_i = x_bar_i - min(fresh neighbours' m_j and x_bar_j)   (signed: < 0 for the rearmost)
    I_i = clip(int k_i s_i dt, 0, v - floor)                 (not wound further at the floor)
    x_bar_dot_d = clip(v - slope g_i - I_i, floor, v)       (v for the rearmost itself)

Split horizon (as in distance-vector routing): each estimate carries the neighbour it was
taken from, and a drone ignores a neighbour's estimate that was taken from itself. Without it,
when transport delay is not fully accounted, a drone's own value comes back from a neighbour a
little older, hence lower; the drone adopts its own echo and the pair freeze on a phantom whose
age never grows (seen with in-memory agents). On a tree this removes every such loop; on graphs
with cycles longer loops are bounded by ``max_age_s``.

Speed adaptation (``speed_adapt_s`` > 0; ``guidance.adaptation``): each drone knows its speed
factor rho_i (achieved over model average speed at the amplitude it flies) and so its top speed
T_i = rho_i v. Then::

    rate of an estimate that is its own = T_i          (its mean: no max() with x_bar_dot)
    ff_i = min(rate of the estimate it follows, T_i)   (a drone that cannot keep up waits)
    x_bar_dot_d = clip((ff_i - slope (g_i + damping_s (x_bar_dot_i - ff_i))) / rho_i, floor, v)

copies advance at their rate (``Gains.advance_floor`` is 0), and a drone faster than the
reference it would replace (T_i > rate + ``SAME_SPEED_MPS``) takes the rear's place only once
more than ``REAR_HYSTERESIS_M`` behind: the overshoot of a fast drone behind the slowest one
used to make it the reference, relay its higher top speed, and the rear role hunted. The same
holds between neighbours' estimates: one whose rate is more than ``SAME_SPEED_MPS`` above the
slowest on offer is taken only once more than ``REAR_HYSTERESIS_M`` below it. Three stock
ArduPlanes abreast (airspeed offsets -0.4 / +0.4 / 0 m/s, ``tests/gcs/test_stock_e2e.py``):
the middle one took whichever of its two neighbours' estimates was a few cm lower, so the
reference it relayed flipped between the slowest drone and the next every ~0.3 s, 0.4 m/s
apart; the end drone's claims of the rear followed, and 5 flights in 10 ended 0.5-1.5 m RMS
apart (with the rule 1 in 8, and 1 in 4 with two CPU hogs, before ``wire.loop.settled_heap``;
the batch figures of wind_mismatch_8 are unchanged, to the digit). In steady
state every drone averages the slowest drone's real speed with g = 0, whatever its airspeed
offset or the wind; without adaptation the gap is Delta v / slope (15-20 m on default_8 with a
4 m/s crosswind and +-1 m/s offsets).

What this cannot do: the reference is whoever is rearmost, at that drone's top speed. While a
fast drone is the rear, fast drones from behind may overtake a slower one ahead, and once that
one falls to the rear everything ahead of it loses the ground at its top speed minus their own
speed at the cap (0.5-0.7 m/s on wind_mismatch_8: up to 2x ``sim.bounds``' time). The bound's
plan meets where its pair's front drone gets at the cap. A front estimate beside the rear one
was tried and was worse; a centralised plan on x_bar + x_bar_dot T / 2 stays within 1.35x the
bound only knowing each drone's speed curve (model speed asked -> achieved) before the
approach, and loses it on rho as learned in flight (``benchmarks/bound_oracle.py``, README
"Formation holding").

The rearmost drone (g = 0) flies straight at v, as in the paper; feeding forward the rear's
*measured* rate instead lets a slow transient of the rearmost become a fixed point in which every
drone, the rearmost included, oscillates at the floor speed (seen in simulation). Copies are
advanced at no less than v, the fastest any drone averages in still air, so a relayed copy can
never undercut its source and no stale minimum can form below the truth.

``floor`` is the average velocity at which the amplitude law reaches its cap A_max (>= epsilon).
The age carried with each estimate bounds how long a value may circulate without being
refreshed by its source (a min-propagation otherwise keeps stale minima forever).

Integral action (``k_i``; off in every config: speed adaptation is what removes the mismatch
gap, the integral alone did not) integrates the *signed* error s_i, not g_i: g_i >= 0, so
its integral could only grow, and a drone that overshot to the rear kept its amplitude, fell
back, and every drone ended at the cap (38-54 m gaps with k_i = 0.02 on default_8). s_i is
g_i for a drone ahead and minus its lead on the nearest neighbour for the rearmost, so the
rearmost unwinds its integral and returns to flying straight at v. The integral is kept in
[0, v - floor] (it only ever has to slow a drone, and by no more than the amplitude cap can)
and is not wound further while x_bar_dot_d sits at the floor (conditional integration). The
rearmost keeps its integral but does not apply it: applied, it slowed the reference itself.
Even so the integral does not hold a formation whose airspeeds differ: the gap to a minimum is
never negative, so a drone's integral unwinds only while it is the rearmost, and among drones
of near-equal speed the rear role passes from one to the next faster than any integral
unwinds; the integrals ratchet up and the whole pack slows below its slowest drone's top
speed. Swept on wind_mismatch_8 (README "Sweeps"): every k_i from 0.0005 to 0.02, with or
without adaptation, ended 2-370 m apart, against 0.2-0.3 m with adaptation alone.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from guidance.graph import EdgeLayout, owner_argmin, owner_min
from guidance.meeting import MeetingConsensus

CONSENSUS_LAWS = ("paper", "rearmost", "meeting")
CURVE_LAWS = ("meeting",)  # the laws that plan on each drone's speed curve
REAR_HYSTERESIS_M = 2.0  # speed adaptation: how far a faster drone may overshoot the rear
SAME_SPEED_MPS = 0.05  # speed adaptation: top speeds closer than this count as equal


def needs_curve(law: str) -> str | None:
    """Why a drone without its speed curve cannot fly ``law`` (None: it can). The one reason
    the agents (``airborne.agent``) and the station's configs (``formation.config``) give."""
    if law not in CURVE_LAWS:
        return None
    return (f"{law!r} plans on each drone's speed curve, which only the simulator measures "
            "(sim.calibration): fgcs simulate, fgcs sweep and the simulated swarm fly it; a "
            "stock autopilot's agent flies paper or rearmost")


def semi_line(s, tau_l: float, tau_h: float, r: float) -> np.ndarray:
    """Non-negative linear saturation, paper ``semi_line`` (``tau_l`` <= output <= ``tau_h``)."""
    return np.minimum(np.maximum((tau_h - tau_l) / r * np.asarray(s) + tau_l, tau_l), tau_h)


class NeighbourValues(NamedTuple):
    """What drone i knows of each neighbour entry, extrapolated to now (shape (E,))."""

    x_bar: np.ndarray
    fresh: np.ndarray | None = None  # bool; None means all fresh
    rear: np.ndarray | None = None  # rearmost estimate [m] (rearmost law only)
    rear_rate: np.ndarray | None = None  # [m/s]
    rear_age: np.ndarray | None = None  # [s]
    rear_echo: np.ndarray | None = None  # bool: that neighbour took its estimate from us
    plan: np.ndarray | None = None  # (E, COLUMNS) estimates (meeting law: guidance.meeting)
    plan_echo: np.ndarray | None = None  # (E, COLUMNS) bool: taken from us
    plan_age: np.ndarray | None = None  # (E,) [s] of drone time (None: one tick, the batch's)


class PaperConsensus:
    """The published non-negative saturated consensus (``x_consensus`` + ``semi_line``)."""

    name = "paper"

    def __init__(self, layout: EdgeLayout, v: float, epsilon: float, slope: float,
                 k_u: float = 1.0, kernel=None) -> None:
        self.layout, self.v, self.epsilon = layout, v, epsilon
        self._kernel = paper_desired if kernel is None else kernel
        self.tau_h = (v - epsilon) / k_u
        self.k_u = k_u
        self.r = k_u * self.tau_h / slope
        self.e = np.zeros(layout.n)

    def desired(self, x_bar, x_bar_dot, nb: NeighbourValues, dt_s: float,
                rho: np.ndarray | None = None) -> np.ndarray:
        """``rho`` (speed factor) is ignored: the published law stays the reference."""
        lay = self.layout
        self.e, out = self._kernel(x_bar, lay.owner, nb.x_bar, nb.fresh, lay.n, self.v,
                                   self.k_u, self.tau_h, self.r)
        return out


def paper_desired(x_bar, owner, nb_x_bar, fresh, n: int, v: float, k_u: float, tau_h: float,
                  r: float):
    """The paper law on arrays: e_i (``x_consensus``, summed over drone i's entries
    ``owner``; stale entries count 0) and x_bar_dot_d (``eq: dot_x_d``). A kernel
    (``guidance.kernels``)."""
    diff = x_bar[owner] - nb_x_bar
    if fresh is not None:
        diff = np.where(fresh, diff, 0.0)
    e = np.bincount(owner, weights=diff, minlength=n)
    return e, v - k_u * semi_line(e, 0.0, tau_h, r)


class RearmostConsensus:
    """Track a distributed estimate of the rearmost drone's x_bar (see module docstring)."""

    name = "rearmost"

    def __init__(self, layout: EdgeLayout, v: float, floor: float, slope: float,
                 k_i: float = 0.0, max_age_s: float = 5.0, damping_s: float = 0.0,
                 kernel=None) -> None:
        """``kernel``: ``rearmost_desired`` (None) or the same function compiled
        (``guidance.kernels``)."""
        self.layout, self.v, self.floor = layout, v, floor
        self.damping_s = damping_s
        self.ff = np.full(layout.n, v)  # achieved speed asked of each drone at g = 0 [m/s]
        self.slope, self.k_i, self.max_age_s = slope, k_i, max_age_s
        self._integrates = bool(np.any(k_i))  # (np.any on a scalar costs ~10 us a tick)
        n = layout.n
        self.rear = np.full(n, np.inf)
        self.rear_rate = np.zeros(n)
        self.rear_age = np.zeros(n)
        self.via = np.full(n, -1)  # entry each estimate was taken from (-1: own x_bar)
        self.integral = np.zeros(n)
        self.e = np.zeros(n)  # own gap g_i [m]
        self._kernel = rearmost_desired if kernel is None else kernel

    def desired(self, x_bar, x_bar_dot, nb: NeighbourValues, dt_s: float,
                rho: np.ndarray | None = None) -> np.ndarray:
        """x_bar_dot_d [m/s] per drone; with ``rho`` (``guidance.adaptation``) the speed
        adaptation of the module docstring. The law's state (``rear``, ``rear_rate``,
        ``rear_age``, ``via``, ``ff``, ``integral``, ``e``) is updated in place."""
        lay = self.layout
        return self._kernel(
            x_bar, x_bar_dot, rho, nb.x_bar, nb.fresh, nb.rear, nb.rear_rate, nb.rear_age,
            nb.rear_echo, lay.owner, lay.starts, lay.with_neighbours, self.v, self.floor,
            self.slope, self.k_i, self.max_age_s, self.damping_s, dt_s, self._integrates,
            self.rear, self.rear_rate, self.rear_age, self.via, self.ff, self.integral, self.e)


def rearmost_desired(x_bar, x_bar_dot, rho, nb_x_bar, fresh, nb_rear, nb_rate, nb_age, echo,
                     owner, starts, drones_with, v, floor, slope, k_i, max_age_s, damping_s,
                     dt_s, integrates,
                     rear, rear_rate, rear_age, via, ff, integral, e):
    """The ``rearmost`` law on arrays (module docstring): x_bar_dot_d [m/s] per drone.

    Inputs per drone (N,): ``x_bar``, ``x_bar_dot``, ``rho`` (None: no speed adaptation);
    per neighbour entry (E,), sorted by the drone ``owner`` that uses it: the neighbours'
    ``nb_x_bar``, ``nb_rear``, ``nb_rate``, ``nb_age``, ``fresh`` and ``echo`` (None: all
    fresh, none an echo), with the layout's ``starts`` and ``drones_with``
    (``EdgeLayout``). The state (N,) ``rear``, ``rear_rate``, ``rear_age``, ``via``,
    ``ff``, ``integral`` and ``e`` is written in place. The per-drone minima over the
    entries are ``guidance.graph.owner_argmin`` and ``owner_min``. A kernel
    (``guidance.kernels``)."""
    n = x_bar.shape[0]
    if rho is not None:
        top = rho * v  # each drone's own top speed [m/s]
    ok = nb_age < max_age_s
    if fresh is not None:
        ok = ok & fresh
    if echo is not None:
        ok = ok & ~echo  # split horizon
    cand = np.where(ok, nb_rear, np.inf)
    # best: each drone's chosen estimate (inf: none); pick: the entry holding it
    if owner.size == 0:
        best, pick = np.full(n, np.inf), np.zeros(n, np.int64)
    elif rho is None:
        best, pick = owner_argmin(cand, owner, starts, drones_with, n)
    else:
        # between neighbours' estimates: one faster than the slowest on offer counts
        # only once REAR_HYSTERESIS_M below it (module docstring)
        slowest = owner_min(np.where(ok, nb_rate, np.inf), owner, starts, drones_with, n)
        key = cand + np.where(nb_rate > slowest[owner] + SAME_SPEED_MPS,
                              REAR_HYSTERESIS_M, 0.0)
        best_key, pick = owner_argmin(key, owner, starts, drones_with, n)
        best = np.where(np.isfinite(best_key), cand[pick], np.inf)
    own = x_bar <= best
    if rho is not None and owner.size:
        # a drone faster than the reference it would replace catches up by itself: it
        # takes the rear's place only beyond REAR_HYSTERESIS_M (no swap, no new reference)
        faster = top > nb_rate[pick] + SAME_SPEED_MPS
        own = np.where(faster, x_bar < best - REAR_HYSTERESIS_M, own)
    # a rearmost relays its top speed: its mean (a max() with the noisy x_bar_dot would
    # bias the reference up in gusts: 2 m of steady gap in paper_flight_2)
    if rho is None:
        own_rate = x_bar_dot
    else:
        own_rate = top
    if owner.size:
        via[:] = np.where(own, -1, pick)
        rear_rate[:] = np.where(own, own_rate, nb_rate[pick])
        rear_age[:] = np.where(own, 0.0, nb_age[pick])
    else:
        rear_rate[:] = own_rate
        rear_age[:] = 0.0
        via[:] = -1
    rear[:] = np.where(own, x_bar, best)
    gap = x_bar - rear  # < 0 only for a faster drone just behind the reference
    e[:] = gap
    if rho is None:  # the rearmost flies at v: its integral is kept, not applied
        raw = np.where(own, v, v - slope * gap - integral)
    else:  # achieved speed asked: the reference less the P term, through rho
        ff[:] = np.minimum(rear_rate, top)  # the slowest waits, it cannot keep up
        lead = gap + damping_s * (x_bar_dot - ff)  # the gap, damped by its rate
        raw = np.where(own, np.inf, (ff - slope * lead) / rho) - integral
    out = np.minimum(np.maximum(raw, floor), v)
    if integrates:
        # I += k_i s dt, s signed (module docstring); held at the floor, kept in range
        if fresh is None:
            direct = nb_x_bar
        else:
            direct = np.where(fresh, nb_x_bar, np.inf)
        nearest = np.minimum(best, owner_min(direct, owner, starts, drones_with, n))
        signed = np.where(np.isfinite(nearest), x_bar - nearest, 0.0)
        wind_up = (raw <= floor) & (signed > 0)
        step = np.where(wind_up, 0.0, k_i * signed * dt_s)
        integral[:] = np.minimum(np.maximum(integral + step, 0.0), v - floor)
    return out


def advance_estimate(rear, rate, age, dt_s, v: float):
    """A relayed rearmost estimate advanced by ``dt_s``: value at max(rate, v), age + dt.
    With speed adaptation ``v`` is 0 (``Gains.advance_floor``): the rate is already the
    rear's top speed or more."""
    return rear + np.maximum(rate, v) * dt_s, age + dt_s


def make_consensus(law: str, layout: EdgeLayout, v: float, epsilon: float, floor: float,
                   slope: float, k_i: float = 0.0, max_age_s: float = 5.0,
                   damping_s: float = 0.0, kernels=None, horizon_s: float = 14.0,
                   curve_s: float = 60.0, lag_s: float = 0.0):
    """Construct a consensus law by name (``CONSENSUS_LAWS``); ``kernels`` a
    ``guidance.kernels.Kernels`` table (None: the numpy functions); ``horizon_s``,
    ``curve_s`` and ``lag_s`` (x_bar's lag, half the window) for ``meeting``."""
    if law == "paper":
        return PaperConsensus(layout, v, epsilon, slope,
                              kernel=None if kernels is None else kernels.paper_desired)
    if law == "rearmost":
        return RearmostConsensus(layout, v, floor, slope, k_i, max_age_s, damping_s,
                                 None if kernels is None else kernels.rearmost_desired)
    if law == "meeting":
        return MeetingConsensus(layout, v, floor, horizon_s, curve_s, lag_s)
    raise ValueError(f"unknown consensus law {law!r}; expected one of {CONSENSUS_LAWS}")
