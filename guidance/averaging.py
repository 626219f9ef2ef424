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
    """Time-weighted moving average over ``window_s`` of N signals sampled at shared times.
    ``kernel``: ``window_update`` or the same function compiled (``guidance.kernels``)."""

    def __init__(self, n: int, window_s: float, capacity: int = 64, kernel=None) -> None:
        if not window_s > 0:
            raise ValueError(f"averaging window must be > 0 s, got {window_s}")
        self.n, self.window_s = n, float(window_s)
        self._inv_w = 1.0 / self.window_s
        self._cap = max(int(capacity), 4)
        self._t = np.zeros(self._cap)  # sample times [s]
        self._x = np.empty((self._cap, n))
        self._i = np.empty((self._cap, n))  # running trapezoid integral of x
        self._head = 0  # index of the oldest stored sample
        self._len = 0
        self.full = False
        self.x_bar = np.zeros(n)
        self.x_bar_dot = np.zeros(n)
        self._kernel = window_update if kernel is None else kernel

    @classmethod
    def for_rate(cls, n: int, window_s: float, dt_s: float, kernel=None) -> MovingAverage:
        """Pre-size the ring for regular samples every ``dt_s`` (no growth while running)."""
        return cls(n, window_s, capacity=math.ceil(window_s / dt_s) + 4, kernel=kernel)

    def _grow(self) -> None:
        order = [(self._head + k) % self._cap for k in range(self._len)]
        cap = 2 * self._cap
        t, x, i = np.zeros(cap), np.empty((cap, self.n)), np.empty((cap, self.n))
        t[: self._len] = self._t[order]
        x[: self._len] = self._x[order]
        i[: self._len] = self._i[order]
        self._t, self._x, self._i, self._cap, self._head = t, x, i, cap, 0

    def update(self, t_s: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Add the sample x(t_s) (N,); return (x_bar, x_bar_dot) at t_s."""
        t_s = float(t_s)
        if self._len:
            if not t_s > self._t[(self._head + self._len - 1) % self._cap]:  # the newest
                return self.x_bar, self.x_bar_dot
            if self._len == self._cap:
                self._grow()
        self._head, self._len, self.full = self._kernel(
            self._t, self._x, self._i, self._head, self._len, t_s, x, self.window_s,
            self._inv_w, self.x_bar, self.x_bar_dot)
        return self.x_bar, self.x_bar_dot


def window_update(ts, xs, ints, head: int, length: int, t_s: float, x, window_s: float,
                  inv_w: float, x_bar, x_bar_dot):
    """Store the sample x(t_s) in the ring (``ts`` times, ``xs`` samples, ``ints`` running
    integrals; ``head`` its oldest entry, ``length`` entries, one free slot at least), drop
    what the window no longer needs and write the window's ``x_bar`` and ``x_bar_dot`` in
    place. Returns (head, length, full). A kernel (``guidance.kernels``): arrays and numbers
    in, no objects, and no new array out (a compiled kernel pays more to return one than to
    compute it)."""
    cap = ts.shape[0]
    slot = (head + length) % cap
    if length == 0:
        ints[slot] = 0.0
    else:
        last = (head + length - 1) % cap
        ints[slot] = ints[last] + (0.5 * (t_s - ts[last])) * (xs[last] + x)
    integral = ints[slot]
    ts[slot] = t_s
    xs[slot] = x
    length += 1
    start = t_s - window_s
    # keep exactly one sample at or before the window start
    while length >= 2 and ts[(head + 1) % cap] <= start:
        head = (head + 1) % cap
        length -= 1
    t_k = ts[head]
    if t_k <= start:
        k1 = (head + 1) % cap
        tau = start - t_k
        x_k = xs[head]
        slope = (xs[k1] - x_k) * (1.0 / (ts[k1] - t_k))
        x_bar[:] = (integral - ints[head] - tau * (x_k + (0.5 * tau) * slope)) * inv_w
        x_bar_dot[:] = (x - x_k - tau * slope) * inv_w
        return head, length, True
    span = t_s - t_k
    if span > 0:
        x_bar[:] = (integral - ints[head]) * (1.0 / span)
        x_bar_dot[:] = (x - xs[head]) * (1.0 / span)
    else:
        x_bar[:] = x
        x_bar_dot[:] = 0.0
    return head, length, False
