r"""Fixed-wing unicycles (paper ``fixed-wing``) with wind, vectorised over N drones.

.. math:: \dot p_i = v_i\,(\cos\theta_i, \sin\theta_i) + w(t),\qquad
          \dot\theta_i = \mathrm{sat}(\omega_i)

``v_i`` [m/s] is each drone's true airspeed (nominal v plus its offset), ``w(t)`` [m/s] the wind:
a steady part plus gusts, each axis an Ornstein-Uhlenbeck process with standard deviation
``gust_std_mps`` and correlation time ``gust_tau_s``, drawn from the simulator's seeded
generator; one gust shared by the formation (drones a few hundred metres apart feel mostly the
same air), or one per drone with ``per_drone``. ``omega`` is held over each step (zero-order
hold, as an autopilot does) and clipped to
``omega_limit`` [rad/s] when set (the authors' plant used pi/4). Integrators: forward Euler (the
authors') or RK4; with omega held, theta is exact and RK4 integrates position to O(dt^5).

The unit heading (cos theta, sin theta) is carried along with theta and turned each step by the
step's angle a (RK4: twice by the half step's), so a step costs one sin of a (``turn_trig``: its
cos is sqrt(1 - sin^2) where the turn-rate limit bounds a), not cos and sin of theta at three
points: at 4 000 drones trig was a third of a sweep's step. The heading is taken afresh from
theta every ``RESYNC_STEPS`` steps, so rounding cannot accumulate, and whenever theta is
replaced from outside. (A series for cos a and sin a was faster still at 4 000 drones and
slower at 8, where a numpy call costs its dispatch whatever it computes; choosing by size would
break a batch's bit-equality with its runs flown alone.)
"""

from __future__ import annotations

import numpy as np

RESYNC_STEPS = 1024  # steps between taking the carried heading afresh from theta
SERIES_MAX_RAD = 0.02  # turn per step up to which sin is its series (``turn_trig``)


class Wind:
    """Steady wind plus per-drone OU gusts [m/s], advanced by ``step(dt_s)``."""

    def __init__(self, n: int, east_mps: float, north_mps: float, gust_std_mps: float,
                 gust_tau_s: float, rng: np.random.Generator, per_drone: bool = False) -> None:
        self.steady = (float(east_mps), float(north_mps))
        self.std, self.tau, self.rng = float(gust_std_mps), float(gust_tau_s), rng
        self.n = n
        k = n if per_drone else 1
        self.gx = rng.normal(0.0, self.std, k) if self.std else np.zeros(k)
        self.gy = rng.normal(0.0, self.std, k) if self.std else np.zeros(k)
        self._sum()

    def _sum(self) -> None:
        self.wx = np.broadcast_to(self.steady[0] + self.gx, (self.n,))
        self.wy = np.broadcast_to(self.steady[1] + self.gy, (self.n,))

    def step(self, dt_s: float) -> None:
        if not self.std:
            return
        a = np.exp(-dt_s / self.tau)
        s = self.std * np.sqrt(1.0 - a * a)
        k = self.gx.size
        self.gx = a * self.gx + s * self.rng.standard_normal(k)
        self.gy = a * self.gy + s * self.rng.standard_normal(k)
        self._sum()


class Unicycles:
    """State (p_x, p_y, theta) of N fixed-wing unicycles."""

    def __init__(self, px, py, theta, airspeed_mps, wind: Wind,
                 omega_limit: float | None = None, integrator: str = "euler",
                 step=None) -> None:
        self.px, self.py = np.array(px, float), np.array(py, float)
        self.theta = np.array(theta, float)
        self.airspeed = np.broadcast_to(np.asarray(airspeed_mps, float), self.px.shape).copy()
        self.wind = wind
        self.omega_limit = omega_limit
        if integrator not in ("euler", "rk4"):
            raise ValueError(f"unknown integrator {integrator!r}; expected 'euler' or 'rk4'")
        self.rk4 = integrator == "rk4"
        self.saturated = np.zeros(self.px.size, bool)
        self._cos = self._sin = self._theta_seen = None
        self._since_sync = 0
        self._step = unicycle_step if step is None else step  # or it compiled

    def velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground velocity p_dot [m/s] (air-relative velocity plus wind)."""
        v = self.airspeed
        c, s = self._heading()
        return v * c + self.wind.wx, v * s + self.wind.wy

    def _heading(self) -> tuple[np.ndarray, np.ndarray]:
        """(cos theta, sin theta): the unit heading the steps carry along with theta, taken
        afresh from theta every ``RESYNC_STEPS`` steps and whenever theta was replaced."""
        th = self.theta
        if self._theta_seen is not th or self._since_sync >= RESYNC_STEPS:
            self._cos, self._sin = np.cos(th), np.sin(th)
            self._theta_seen, self._since_sync = th, 0
        return self._cos, self._sin

    def step(self, omega: np.ndarray, dt_s: float) -> None:
        """Advance by ``dt_s`` with ``omega`` [rad/s] held (clipped to the plant limit).
        The state arrays are updated in place (``unicycle_step``)."""
        c0, s0 = self._heading()
        self._step(self.px, self.py, self.theta, c0, s0, self.airspeed, self.wind.wx,
                   self.wind.wy, omega, dt_s, self.omega_limit, self.rk4, self.saturated)
        self._since_sync += 1
        self.wind.step(dt_s)


def unicycle_step(px, py, theta, c0, s0, v, wx, wy, omega, dt_s: float, lim, rk4: bool,
                  saturated) -> None:
    """One step of the unicycles in place: position, theta, the carried heading (c0, s0) and,
    with a turn-rate limit ``lim`` [rad/s] (None: none), which drones it clipped. A kernel
    (``guidance.kernels``: arrays and numbers, nothing returned), compiled by ``sim.compiled``."""
    if lim is not None:
        saturated[:] = np.abs(omega) > lim
        omega = np.minimum(np.maximum(omega, -lim), lim)
    if rk4:
        # RK4 with omega held is Simpson's rule for cos, sin over theta .. theta + 2a:
        # (h0 + 4 h0 r + h0 r^2) / 6 = h_half (2 + cos a) / 3 for the heading h and r = e^ia
        h = 0.5 * dt_s
        if lim is None:
            ca, sa = turn_trig(h * omega, None)
        else:
            ca, sa = turn_trig(h * omega, h * lim)
        c_half, s_half = c0 * ca - s0 * sa, s0 * ca + c0 * sa
        c1, s1 = c_half * ca - s_half * sa, s_half * ca + c_half * sa
        k = (2.0 + ca) * (1.0 / 3.0)
        px += dt_s * (v * (c_half * k) + wx)
        py += dt_s * (v * (s_half * k) + wy)
    else:
        if lim is None:
            ca, sa = turn_trig(dt_s * omega, None)
        else:
            ca, sa = turn_trig(dt_s * omega, dt_s * lim)
        c1, s1 = c0 * ca - s0 * sa, s0 * ca + c0 * sa
        px += dt_s * (v * c0 + wx)
        py += dt_s * (v * s0 + wy)
    theta += dt_s * omega
    c0[:] = c1
    s0[:] = s1


def turn_trig(a: np.ndarray, a_max: float | None) -> tuple[np.ndarray, np.ndarray]:
    """cos a, sin a of a step's turn angle a [rad], |a| <= ``a_max`` (the turn-rate limit
    times the step; None: unbounded). Where the bound keeps |a| <= ``SERIES_MAX_RAD``, sin a
    is its Taylor series to a^7 (truncation below 1e-19 relative: within an ulp of libm's,
    at a tenth of its cost where the arithmetic is fused, compiled or over many drones);
    where it keeps cos a > 0, cos a is sqrt(1 - sin^2 a) (within an ulp of libm's, for a
    square root's cost: 6 us against 45 us at 4 000 drones); else np.cos. The choice is the
    step's, never the drones' values, so a batch runs the same arithmetic as each of its runs
    alone."""
    if a_max is not None and a_max <= SERIES_MAX_RAD:
        a2 = a * a
        s = a * (1.0 - a2 * (1.0 / 6.0) * (1.0 - a2 * (1.0 / 20.0) * (1.0 - a2 * (1.0 / 42.0))))
        return np.sqrt(1.0 - s * s), s
    s = np.sin(a)
    if a_max is not None and a_max < 1.5:
        return np.sqrt(1.0 - s * s), s
    return np.cos(a), s
