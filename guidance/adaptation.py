r"""Speed factor: how fast a drone really averages against the amplitude law's model.

Symbols: ``rho`` [1] the speed factor, ``x`` [m] path parameter, ``a`` [m] amplitude flown,
``s`` [m/s] the model's average speed at that amplitude, ``tau_s`` [s] the estimate's time
constant, ``v`` [m/s] nominal speed, ``w`` [rad/s], ``k_a`` [1] the paper's amplitude gain.

The amplitude laws (``guidance.amplitude``) assume ideal tracking in still air at airspeed v:
an amplitude A gives the average path speed s(A) = (2v/pi) E((A w / v)^2). A real drone differs:
its airspeed is off by a few tenths of a m/s (ArduPlane's TECS holds its own airspeed estimate),
a crosswind makes it crab (at A = 0 it averages sqrt(v^2 - W^2)) and makes the oscillation
cost more speed than the model says (the up- and downwind halves differ), a head or tailwind
adds or takes away. Each of these leaves a steady gap Delta v / slope in a consensus built on
the model (15-20 m with +-1 m/s offsets and a 4 m/s crosswind on default_8).

The drone measures its own factor: over one whole period T = 2 pi / w (which removes the
oscillation's ripple at w and 2w, in wind too),

.. math:: \rho_{meas} = \frac{x(t) - x(t-T)}{\int_{t-T}^{t} s(A(\tau))\,d\tau}

the distance it covered against the distance the model says its amplitude history covers, and
low-passes it with ``tau_s``. Its top speed (A = 0) is then rho v, and a desired *achieved*
average velocity u is asked of the amplitude law as u / rho (``guidance.consensus``, the
``rearmost`` law's speed adaptation).

s(A) is what the amplitude law *in use* says A gives (``velocity_at_amplitude``): the exact
average (2v/pi) E((A w / v)^2) for the ``exact`` law, the paper's fitted ``A_i`` inverted for
``k_a``. Asking u / rho of a law only gives u if rho was measured against that same law. With
the exact average as the model under the ``k_a`` law, the fit's error (at small A it gets
k_a^2 / 2 = 0.91 of the slow-down it asks) stayed as a steady gap: 0.37 m in paper_flight_2
without wind (its +-0.1 m/s need a 0.2 m/s slow-down), 0.00 m measured against the law.
"""

from __future__ import annotations

import numpy as np

from guidance.amplitude import velocity_at_amplitude
from guidance.averaging import MovingAverage

RHO_RANGE = (0.5, 1.5)


class SpeedFactor:
    """Low-passed achieved / model average speed per drone (1 until a period is seen)."""

    def __init__(self, n: int, v: float, w: float, tau_s: float,
                 dt_hint_s: float | None = None, law: str = "exact", k_a=1.35) -> None:
        if not tau_s > 0:
            raise ValueError(f"speed adaptation time constant must be > 0 s, got {tau_s}")
        period = 2.0 * np.pi / w
        self.v, self.w, self.tau_s = v, w, float(tau_s)
        self.law, self.k_a = law, k_a  # the amplitude law in use: the model of s(A)
        self.window = (MovingAverage.for_rate(2 * n, period, dt_hint_s) if dt_hint_s
                       else MovingAverage(2 * n, period))
        self.n = n
        self.rho = np.ones(n)
        self._model_m = np.zeros(n)  # integral of the model's speed [m]
        self._t: float | None = None

    def update(self, t_s: float, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Add the sample at ``t_s``: path parameter ``x`` and the amplitude ``a`` flown since
        the previous sample. Returns rho (N,)."""
        if self._t is not None:
            dt = t_s - self._t
            if not dt > 0:
                return self.rho
            s = velocity_at_amplitude(a, self.v, self.w, self.law, self.k_a)
            self._model_m = self._model_m + s * dt
            if self.window.full:
                rates = self.window.x_bar_dot
                achieved, model = rates[: self.n], rates[self.n:]
                ok = model > 0.1 * self.v
                meas = np.clip(np.where(ok, achieved / np.where(ok, model, 1.0), self.rho),
                               *RHO_RANGE)
                self.rho = self.rho + (meas - self.rho) * min(dt / self.tau_s, 1.0)
        self._t = t_s
        self.window.update(t_s, np.concatenate([x, self._model_m]))
        return self.rho
