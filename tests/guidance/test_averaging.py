"""The moving window x_bar: exact for regular samples, time-weighted for irregular ones."""

import numpy as np
import pytest

from guidance.averaging import MovingAverage


def _reference(ts, xs, t, window):
    """Integral of the piecewise-linear interpolant over [t - window, t], dense quadrature."""
    grid = np.linspace(max(t - window, ts[0]), t, 200001)
    vals = np.interp(grid, ts, xs)
    return np.trapezoid(vals, grid) / (grid[-1] - grid[0])


def test_regular_samples_give_trapezoid_mean_of_samples():
    dt, n_win = 0.01, 1047
    window = n_win * dt
    ma = MovingAverage.for_rate(3, window, dt)
    rng = np.random.default_rng(0)
    xs = np.cumsum(rng.normal(1.0, 0.5, (3000, 3)), axis=0)
    for k in range(3000):
        xb, xbd = ma.update(k * dt, xs[k])
    seg = xs[-n_win - 1:]
    ref = (seg[0] / 2 + seg[1:-1].sum(axis=0) + seg[-1] / 2) / n_win
    assert np.allclose(xb, ref, rtol=1e-12, atol=1e-9)
    assert np.allclose(xbd, (xs[-1] - xs[-n_win - 1]) / window)
    assert ma.full


def test_irregular_samples_are_time_weighted():
    rng = np.random.default_rng(3)
    ts = np.cumsum(rng.uniform(0.01, 0.4, 400))
    xs = np.sin(ts) * 10 + ts * 8
    window = 2 * np.pi / 0.6
    ma = MovingAverage(1, window, capacity=4)  # forces the ring to grow
    for t, x in zip(ts, xs, strict=True):
        xb, _ = ma.update(t, np.array([x]))
        if t > ts[0] + window + 1:
            assert xb[0] == pytest.approx(_reference(ts, xs, t, window), rel=1e-9)


def test_before_a_full_window_reports_mean_since_start():
    ma = MovingAverage(1, 10.0)
    ma.update(0.0, np.array([0.0]))
    xb, xbd = ma.update(2.0, np.array([4.0]))
    assert not ma.full and xb[0] == pytest.approx(2.0) and xbd[0] == pytest.approx(2.0)


def test_repeated_or_reordered_samples_are_ignored():
    ma = MovingAverage(1, 1.0)
    ma.update(0.0, np.array([0.0]))
    first = ma.update(1.0, np.array([1.0]))[0].copy()
    again = ma.update(0.5, np.array([100.0]))[0]
    assert np.array_equal(first, again)


def test_constant_velocity_signal_lags_half_window():
    v, window, dt = 8.0, 10.0, 0.05
    ma = MovingAverage.for_rate(1, window, dt)
    for k in range(600):
        xb, xbd = ma.update(k * dt, np.array([v * k * dt]))
    t = 599 * dt
    assert xb[0] == pytest.approx(v * (t - window / 2))
    assert xbd[0] == pytest.approx(v)


def test_invalid_window_is_refused():
    with pytest.raises(ValueError, match="window must be > 0"):
        MovingAverage(1, 0.0)
