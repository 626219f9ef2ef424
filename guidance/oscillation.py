r"""The oscillation gamma = A sin(w t) with a smooth amplitude, paper ``gamma_eq`` and ``dotgamma``.

Symbols: ``a`` [m] amplitude A, ``a_dot`` [m/s], ``a_ddot`` [m/s^2]; ``w`` [rad/s]; ``t_s`` [s];
``w_f`` [rad/s] the amplitude filter's natural frequency.

The consensus asks for an amplitude A_d that changes step by step. Feeding it to gamma directly
makes A jump, and the field's derivative then spikes (the authors' code ignores A_dot and sees a
-40 rad/s turn-rate spike when the oscillation switches on: NOTES.md erratum 6). Here A follows
A_d through a critically damped second-order filter

.. math:: \ddot A = w_f^2 (A_d - A) - 2 w_f \dot A

integrated exactly for A_d held over each step, so A, A_dot and A_ddot are the filter's own
consistent states and enter gamma's derivatives exactly:

.. math:: \dot\gamma = \dot A \sin wt + A w \cos wt,\qquad
          \ddot\gamma = \ddot A \sin wt + 2\dot A w\cos wt - A w^2 \sin wt .

A never jumps; from rest it reaches a step in A_d without overshoot (63 % after about 2.1/w_f).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class Gamma(NamedTuple):
    gamma: np.ndarray
    gamma_dot: np.ndarray
    gamma_ddot: np.ndarray


class AmplitudeFilter:
    """Critically damped second-order filter of the amplitude, vectorised over N drones.
    ``FormationGuidance`` steps it through ``guidance.gvf.steer`` (a kernel); ``step`` is
    the same ``filter_step`` for a caller on its own."""

    def __init__(self, n: int, w_f: float, a0=0.0) -> None:
        if w_f <= 0:
            raise ValueError(f"amplitude filter frequency must be > 0 rad/s, got {w_f}")
        self.w_f = float(w_f)
        self.a = np.full(n, a0, float)
        self.a_dot = np.zeros(n)
        self.a_ddot = np.zeros(n)
        self._dt, self._decay = None, 1.0

    def step(self, a_d: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance ``dt_s`` towards ``a_d`` (held); returns (A, A_dot, A_ddot) at the new time."""
        filter_step(self.a, self.a_dot, self.a_ddot, a_d, self.w_f, dt_s, self.decay(dt_s))
        return self.a, self.a_dot, self.a_ddot

    def decay(self, dt_s: float) -> float:
        """exp(-w_f dt_s), kept for the last step length."""
        if dt_s != self._dt:
            self._dt, self._decay = dt_s, float(np.exp(-self.w_f * dt_s))
        return self._decay


def filter_step(a, a_dot, a_ddot, a_d, w, dt_s: float, decay: float) -> None:
    """The filter's exact step, in place: (A, A_dot, A_ddot) after ``dt_s`` with A_d held,
    for ``decay`` = exp(-w dt_s). The error e = A - A_d evolves as (e0 + c2 t) exp(-w t).
    (In place: a compiled kernel pays more to return a new array than to compute one.)"""
    e0 = a - a_d
    c2 = a_dot + w * e0
    q = e0 + c2 * dt_s
    e = q * decay
    e_dot = (c2 - w * q) * decay
    a[:] = a_d + e
    a_dot[:] = e_dot
    a_ddot[:] = (-w * w) * e - (2.0 * w) * e_dot


def oscillation(a, a_dot, a_ddot, w: float, t_s: float) -> Gamma:
    """gamma, gamma_dot, gamma_ddot at time ``t_s`` (``gamma_eq``, ``dotgamma``)."""
    s, c = math.sin(w * t_s), math.cos(w * t_s)
    gamma = a * s
    return Gamma(gamma, a_dot * s + a * (w * c),
                 a_ddot * s + a_dot * (2.0 * w * c) - (w * w) * gamma)
