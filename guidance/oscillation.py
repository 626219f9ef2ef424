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
    """Critically damped second-order filter of the amplitude, vectorised over N drones."""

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
        w = self.w_f
        if dt_s != self._dt:
            self._dt, self._decay = dt_s, float(np.exp(-w * dt_s))
        decay = self._decay
        e0 = self.a - a_d
        c2 = self.a_dot + w * e0
        q = e0 + c2 * dt_s
        e = q * decay
        e_dot = (c2 - w * q) * decay
        self.a = a_d + e
        self.a_dot = e_dot
        self.a_ddot = (-w * w) * e - (2.0 * w) * e_dot
        return self.a, self.a_dot, self.a_ddot


def oscillation(a, a_dot, a_ddot, w: float, t_s: float) -> Gamma:
    """gamma, gamma_dot, gamma_ddot at time ``t_s`` (``gamma_eq``, ``dotgamma``)."""
    s, c = math.sin(w * t_s), math.cos(w * t_s)
    gamma = a * s
    return Gamma(gamma, a_dot * s + a * (w * c),
                 a_ddot * s + a_dot * (2.0 * w * c) - (w * w) * gamma)
