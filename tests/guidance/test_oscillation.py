"""The amplitude filter never jumps, and gamma's derivatives carry A_dot and A_ddot."""

import numpy as np
import pytest

from guidance.oscillation import AmplitudeFilter, oscillation


def test_step_response_is_smooth_without_overshoot():
    f = AmplitudeFilter(1, w_f=2.0)
    dt = 0.01
    a = [f.step(np.array([10.0]), dt)[0][0] for _ in range(1000)]
    # no jump: the fastest a critically damped filter moves is step * w_f / e
    assert max(np.abs(np.diff(a))) <= 10.0 * 2.0 / np.e * dt * 1.001
    assert max(a) <= 10.0 and a[-1] == pytest.approx(10.0, abs=1e-6)


def test_filter_states_are_consistent_derivatives():
    f = AmplitudeFilter(2, w_f=1.5)
    dt = 1e-3
    rng = np.random.default_rng(0)
    a_d = np.array([5.0, 12.0])
    hist = []
    for k in range(3000):
        if k % 700 == 0:
            a_d = rng.uniform(0, 12, 2)
        hist.append(tuple(x.copy() for x in f.step(a_d, dt)))
    a = np.array([h[0] for h in hist])
    a_dot = np.array([h[1] for h in hist])
    a_ddot = np.array([h[2] for h in hist])
    # away from the A_d switches, where A_ddot jumps and central differences are O(dt) off
    inner = np.r_[5:695, 705:1395, 1405:2095, 2105:2795]
    # central differences err by dt^2 |A_dddot| / 6 <= 1e-6 * w_f^3 * 12 m ~ 4e-5
    assert np.allclose(np.gradient(a, dt, axis=0)[inner], a_dot[inner], atol=1e-4)
    assert np.allclose(np.gradient(a_dot, dt, axis=0)[inner], a_ddot[inner], atol=2e-3)


def test_gamma_derivatives_include_amplitude_rate():
    w = 0.6
    a0, a1, a2 = 4.0, 0.7, -0.2

    def gamma_at(t):
        return (a0 + a1 * t + 0.5 * a2 * t * t) * np.sin(w * t)
    t, h = 1.3, 1e-4
    g = oscillation(a0 + a1 * t + 0.5 * a2 * t**2, a1 + a2 * t, a2, w, t)
    assert g.gamma == pytest.approx(gamma_at(t))
    assert g.gamma_dot == pytest.approx((gamma_at(t + h) - gamma_at(t - h)) / (2 * h), rel=1e-7)
    second = (gamma_at(t + h) - 2 * gamma_at(t) + gamma_at(t - h)) / h**2
    assert g.gamma_ddot == pytest.approx(second, rel=1e-5)


def test_filter_frequency_must_be_positive():
    with pytest.raises(ValueError, match="must be > 0"):
        AmplitudeFilter(1, 0.0)
