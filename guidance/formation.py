r"""One control tick of the formation guidance for N drones (paper ``fig_control``).

This is what both the batch simulator and an airborne agent call: the agent with N = 1 and the
neighbour values it received, the simulator with all drones and their neighbours' current values.

Per drone, each tick (time is passed in, never read from a clock):

1. ``observe``: path parameter x [m] (unwrapped on closed paths), x_bar [m] and x_bar_dot [m/s]
   over the law's window (``guidance.averaging``), phi and its derivatives at p;
2. ``control``: consensus -> x_bar_dot_d [m/s] (``eq: dot_x_d``) -> A_d [m] (``A_i`` or exact,
   capped) -> filtered A, A_dot, A_ddot -> gamma (``gamma_eq``) -> field f, f_dot (``gvf``) ->
   omega [rad/s] (``heading_controller``).

The window is ``window_periods`` T with T = 2 pi / w: one period is the paper's; half a period
already removes the path speed's ripple, which is at 2w under ideal tracking, with half the lag.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from guidance import amplitude as amp
from guidance.adaptation import SpeedFactor
from guidance.averaging import MovingAverage
from guidance.consensus import NeighbourValues, make_consensus
from guidance.graph import EdgeLayout
from guidance.kernels import NUMPY, Kernels
from guidance.oscillation import AmplitudeFilter
from guidance.pathset import PathSet

PER_DRONE_GAINS = ("v", "k_e", "k_n", "k_a", "a_max", "slope", "k_i", "max_age_s", "damping_s")


@dataclass(frozen=True)
class Gains:
    """Guidance gains in SI units (symbols as in the paper).

    The gains of ``PER_DRONE_GAINS`` may also be arrays of shape (N,), one value per drone:
    a sweep flies many formations with different gains side by side in one step loop
    (``sim.batch``). The others set shapes or a filter's constants and stay scalars."""

    v: float  # nominal speed [m/s]
    w: float  # oscillation frequency [rad/s]
    k_e: float = 0.18  # [1/s]
    k_n: float = 1.0  # [rad/s]
    amplitude_law: str = "k_a"
    k_a: float = 1.35
    a_max: float | None = None  # [m]; None = 0.97 v/w
    w_f: float = 2.0  # amplitude filter natural frequency [rad/s]
    consensus_law: str = "paper"
    slope: float = 0.07  # d x_bar_dot_d / d e [1/s]
    k_i: float = 0.0  # [1/s^2]
    max_age_s: float = 5.0  # rearmost estimate age limit [s]
    window_periods: float = 1.0
    omega_max: float | None = None  # controller clip [rad/s]
    speed_adapt_s: float = 0.0  # speed-factor time constant [s] (rearmost law); 0: off
    damping_s: float = 0.0  # gap-rate term [s] (rearmost law with speed adaptation)
    horizon_s: float = 14.0  # meeting law: the plan's least time to meet [s]
    curve_s: float = 60.0  # meeting law: speeds asked through the curve this long [s]

    @property
    def period_s(self) -> float:
        return 2.0 * np.pi / self.w

    @property
    def amplitude_cap(self) -> float:
        return 0.97 * self.v / self.w if self.a_max is None else self.a_max

    @property
    def epsilon(self) -> float:
        """Paper ``epsilon``: x_bar_dot_d at which the amplitude law asks A = v/w [m/s]."""
        eps = (amp.epsilon_k_a(self.v, self.k_a) if self.amplitude_law == "k_a"
               else amp.epsilon_exact(self.v))
        return float(eps) if np.ndim(eps) == 0 else eps

    @property
    def adaptive(self) -> bool:
        return self.speed_adapt_s > 0 and self.consensus_law in ("rearmost", "meeting")

    @property
    def advance_floor(self) -> float:
        """Least rate a relayed rearmost estimate advances at [m/s] (``advance_estimate``)."""
        return 0.0 if self.adaptive else self.v

    @property
    def floor(self) -> float:
        """x_bar_dot_d at which the amplitude law reaches its cap [m/s] (>= epsilon)."""
        f = np.maximum(self.epsilon, amp.velocity_at_amplitude(
            self.amplitude_cap, self.v, self.w, self.amplitude_law, self.k_a))
        return float(f) if np.ndim(f) == 0 else f


class FormationGuidance:
    """Stateful guidance of N drones: moving averages, consensus state, amplitude filters."""

    def __init__(self, paths: PathSet, layout: EdgeLayout, gains: Gains,
                 dt_hint_s: float | None = None, kernels: Kernels = NUMPY) -> None:
        """``kernels``: how the per-tick arithmetic runs (``guidance.kernels``)."""
        n = paths.n
        self.paths, self.layout, self.gains = paths, layout, gains
        self.kernels = kernels
        window = gains.window_periods * gains.period_s
        kw = kernels.window_update
        self.average = (MovingAverage.for_rate(n, window, dt_hint_s, kw) if dt_hint_s
                        else MovingAverage(n, window, kernel=kw))
        self.law = make_consensus(gains.consensus_law, layout, gains.v, gains.epsilon,
                                  gains.floor, gains.slope, gains.k_i, gains.max_age_s,
                                  gains.damping_s, kernels, gains.horizon_s, gains.curve_s,
                                  window / 2)
        self.filter = AmplitudeFilter(n, gains.w_f)  # stepped by kernels.steer
        self._a_cap = gains.amplitude_cap  # [m] (a property: computed once, not per tick)
        self.speed = (SpeedFactor(n, gains.v, gains.w, gains.speed_adapt_s, dt_hint_s,
                                  gains.amplitude_law, gains.k_a)
                      if gains.adaptive else None)
        self.x: np.ndarray | None = None
        self.x_bar = np.zeros(n)
        self.x_bar_dot = np.zeros(n)
        self.x_bar_dot_d = np.full(n, gains.v)
        self.capped = np.zeros(n, bool)
        self.ev = None
        self.gamma = np.zeros(n)
        self.omega = np.zeros(n)
        self.inside = np.ones(n, bool)

    def retuned(self, gains: Gains, dt_hint_s: float | None = None) -> FormationGuidance:
        """A guidance with new gains that continues this one's flight (a PARAM_SET in the air).

        Carried over: the unwrapped x, the amplitude filter's A, A_dot, A_ddot (A never
        jumps), the moving average when the window length is unchanged (else it refills),
        and the consensus law's state when the law is unchanged. ``self`` is left untouched,
        so a caller can swap the new guidance in whole."""
        new = FormationGuidance(self.paths, self.layout, gains, dt_hint_s, self.kernels)
        new.x = None if self.x is None else self.x.copy()
        f = new.filter
        f.a, f.a_dot, f.a_ddot = self.filter.a.copy(), self.filter.a_dot.copy(), \
            self.filter.a_ddot.copy()
        if new.average.window_s == self.average.window_s:
            new.average = copy.deepcopy(self.average)
        if (new.speed is not None and self.speed is not None and new.speed.w == self.speed.w
                and new.speed.v == self.speed.v):
            new.speed = copy.deepcopy(self.speed)
            new.speed.tau_s = gains.speed_adapt_s
            # measured against the new amplitude law from now on (rho is carried, not reset)
            new.speed.law, new.speed.k_a = gains.amplitude_law, gains.k_a
        if new.law.name == self.law.name:
            for name, value in vars(self.law).items():
                if isinstance(value, np.ndarray) and name != "layout":
                    setattr(new.law, name, value.copy())
                elif name in ("curves", "elapsed_s"):  # the meeting law's
                    setattr(new.law, name, value)
        new.x_bar, new.x_bar_dot = self.x_bar.copy(), self.x_bar_dot.copy()
        new.x_bar_dot_d = np.minimum(self.x_bar_dot_d, gains.v)
        new.ev, new.gamma, new.omega = self.ev, self.gamma.copy(), self.omega.copy()
        return new

    @property
    def amplitude(self) -> np.ndarray:
        return self.filter.a

    @property
    def phi(self) -> np.ndarray:
        return self.ev.phi

    @property
    def e(self) -> np.ndarray:
        """The law's consensus input per drone [m] (e_i, or own gap g_i for ``rearmost``)."""
        return self.law.e

    def observe(self, t_s: float, px: np.ndarray, py: np.ndarray):
        """Measure x, update x_bar; returns (x, x_bar, x_bar_dot)."""
        self.x = self.paths.parameter(px, py, self.x)
        self.ev = self.paths.evaluate(px, py)
        self.x_bar, self.x_bar_dot = self.average.update(t_s, self.x)
        if self.speed is not None:
            self.speed.update(t_s, self.x, self.filter.a)
        return self.x, self.x_bar, self.x_bar_dot

    def control(self, t_s: float, dt_s: float, vx: np.ndarray, vy: np.ndarray,
                nb: NeighbourValues | None, hold: bool = False) -> np.ndarray:
        """Heading-rate command [rad/s] given ground velocity p_dot [m/s] and neighbour values.

        ``hold`` (with every neighbour stale) keeps the last x_bar_dot_d, so the amplitude is
        held rather than driven by a consensus that has no input."""
        g = self.gains
        if not hold:
            rho = None if self.speed is None else self.speed.rho
            self.x_bar_dot_d = self.law.desired(self.x_bar, self.x_bar_dot, nb, dt_s, rho)
        k, a_cap = self.kernels, self._a_cap
        if g.amplitude_law == "k_a":
            a_d, self.capped = k.capped_k_a(self.x_bar_dot_d, g.v, g.w, g.k_a, a_cap)
        else:
            a_d, self.capped = k.capped_exact(self.x_bar_dot_d, g.v, g.w, a_cap,
                                              *amp.EXACT_TABLE)
        f, ev = self.filter, self.ev
        self.omega, self.inside = k.steer(
            a_d, f.a, f.a_dot, f.a_ddot, f.w_f, dt_s, f.decay(dt_s), g.w, t_s, ev.phi, ev.gx,
            ev.gy, ev.hxx, ev.hxy, ev.hyy, vx, vy, g.k_e, g.k_n, g.v, g.omega_max, self.gamma)
        return self.omega
