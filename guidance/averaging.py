r"""Moving-window average x_bar of the path parameter (``eq: dot_bar_x``, ``x_consensus``).

Symbols: ``x`` [m] path parameter, ``x_bar`` [m] its window average, ``x_bar_dot`` [m/s] the
average's rate, ``window_s`` [s] the window (T = 2 pi / w for the paper's law), ``t_s`` [s].

The paper prints x_bar := (1/T) int_0^T x dt; what is meant and flown is the moving window
(NOTES.md erratum 5):

.. math:: \bar x(t) = \frac{1}{T}\int_{t-T}^{t} x(\tau)\,d\tau,\qquad
          \dot{\bar x}(t) = \frac{x(t) - x(t-T)}{T}.

Samples may arrive at irregular times, so x is taken piecewise linear between samples and the
integral is a running trapezoid sum I(t): each sample costs O(N), whatever the window length.
The window start falls between two stored samples, where I is evaluated exactly for the
piecewise-linear x. For regular samples this is exactly the trapezoid mean of the samples in the
window. Until a full window has been seen, x_bar is the mean since the first sample and
``full`` is False. A sample not later than the previous one is ignored (UDP reorders).
"""

from __future__ import annotations

import math

import numpy as np


class MovingAverage:
    """Time-weighted moving average over ``window_s`` of N signals sampled at shared times."""

    def __init__(self, n: int, window_s: float, capacity: int = 64) -> None:
        if not window_s > 0:
            raise ValueError(f"averaging window must be > 0 s, got {window_s}")
        self.n, self.window_s = n, float(window_s)
        self._inv_w = 1.0 / self.window_s
        self._cap = max(int(capacity), 4)
        self._t = [0.0] * self._cap  # sample times: Python floats, cheap to compare
        self._x = np.empty((self._cap, n))
        self._i = np.empty((self._cap, n))  # running trapezoid integral of x
        self._head = 0  # index of the oldest stored sample
        self._len = 0
        self.full = False
        self.x_bar = np.zeros(n)
        self.x_bar_dot = np.zeros(n)

    @classmethod
    def for_rate(cls, n: int, window_s: float, dt_s: float) -> MovingAverage:
        """Pre-size the ring for regular samples every ``dt_s`` (no growth while running)."""
        return cls(n, window_s, capacity=math.ceil(window_s / dt_s) + 4)

    def _grow(self) -> None:
        order = [(self._head + k) % self._cap for k in range(self._len)]
        cap = 2 * self._cap
        x, i = np.empty((cap, self.n)), np.empty((cap, self.n))
        x[: self._len] = self._x[order]
        i[: self._len] = self._i[order]
        self._t = [self._t[k] for k in order] + [0.0] * (cap - self._len)
        self._x, self._i, self._cap, self._head = x, i, cap, 0

    def update(self, t_s: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Add the sample x(t_s) (N,); return (x_bar, x_bar_dot) at t_s."""
        t_s = float(t_s)
        ts, cap = self._t, self._cap
        if self._len == 0:
            integral = np.zeros(self.n)
        else:
            last = (self._head + self._len - 1) % cap
            if not t_s > ts[last]:
                return self.x_bar, self.x_bar_dot
            integral = self._i[last] + (0.5 * (t_s - ts[last])) * (self._x[last] + x)
            if self._len == cap:
                self._grow()
                ts, cap = self._t, self._cap
        slot = (self._head + self._len) % cap
        ts[slot] = t_s
        self._x[slot] = x
        self._i[slot] = integral
        self._len += 1
        start = t_s - self.window_s
        head = self._head
        # keep exactly one sample at or before the window start
        while self._len >= 2 and ts[(head + 1) % cap] <= start:
            head = (head + 1) % cap
            self._len -= 1
        self._head = head
        t_k = ts[head]
        if t_k <= start:
            self.full = True
            k1 = (head + 1) % cap
            tau = start - t_k
            x_k = self._x[head]
            slope = (self._x[k1] - x_k) * (1.0 / (ts[k1] - t_k))
            self.x_bar = (integral - self._i[head] - tau * (x_k + (0.5 * tau) * slope)) * \
                self._inv_w
            self.x_bar_dot = (x - x_k - tau * slope) * self._inv_w
        else:
            self.full = False
            span = t_s - t_k
            if span > 0:
                self.x_bar = (integral - self._i[head]) * (1.0 / span)
                self.x_bar_dot = (x - self._x[head]) * (1.0 / span)
            else:
                self.x_bar = np.array(x, float)
                self.x_bar_dot = np.zeros(self.n)
        return self.x_bar, self.x_bar_dot
