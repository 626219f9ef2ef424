"""Amplitude laws against closed forms and quadrature (NOTES erratum 4)."""

import numpy as np
import pytest
from scipy.integrate import quad

from guidance import amplitude as amp


@pytest.mark.parametrize(("v", "w"), [(8.0, 0.6), (16.0, 0.6), (16.0, 1.0), (20.0, 0.3)])
def test_elliptic_average_matches_quadrature_of_eq_xidot(v, w):
    period = 2 * np.pi / w
    for ratio in (0.0, 0.3, 0.7, 0.97, 1.0):
        a = ratio * v / w
        ref = quad(lambda t, a=a: np.sqrt(max(v**2 - (a * w * np.cos(w * t)) ** 2, 0.0)),
                   0, period, limit=200)[0] / period
        assert amp.average_velocity(a, v, w) == pytest.approx(ref, rel=1e-9)


def test_minimum_average_is_two_v_over_pi():
    assert amp.average_velocity(8.0 / 0.6, 8.0, 0.6) == pytest.approx(2 * 8.0 / np.pi)
    assert amp.epsilon_exact(8.0) == pytest.approx(2 * 8.0 / np.pi)


def test_epsilon_of_k_a_law_gives_a_equal_v_over_w():
    for v, w, k_a in ((8.0, 0.6, 1.35), (16.0, 0.6, 1.35), (10.0, 1.1, 1.2)):
        eps = amp.epsilon_k_a(v, k_a)
        assert eps == pytest.approx(v * np.sqrt(k_a**2 - 1) / k_a)
        assert amp.amplitude_k_a(eps, v, w, k_a) == pytest.approx(v / w)
        assert amp.amplitude_k_a(v, v, w, k_a) == 0.0


def test_exact_inverse_round_trip():
    v, w = 16.0, 0.6
    a = np.linspace(0.0, v / w, 301)
    back = amp.amplitude_exact(amp.average_velocity(a, v, w), v, w)
    assert np.allclose(back, a, atol=1e-8 * v / w)
    xd = np.linspace(2 * v / np.pi, v, 301)
    assert np.allclose(amp.average_velocity(amp.amplitude_exact(xd, v, w), v, w), xd, atol=1e-9)
    m = np.r_[np.random.default_rng(0).uniform(0, 1, 100000), 1 - np.logspace(-12, -1, 500),
              np.logspace(-12, -1, 500)]
    a = np.sqrt(m) * v / w
    assert np.abs(amp.amplitude_exact(amp.average_velocity(a, v, w), v, w) - a).max() < 1e-8 * v / w


def test_k_a_fit_is_independent_of_v_and_w_and_near_paper_value():
    fits = [amp.fit_k_a(v, w) for v in (8.0, 16.0) for w in (0.3, 0.6, 1.0)]
    assert np.ptp(fits) < 1e-9  # depends on A w / v only
    assert 1.34 < fits[0] < 1.38  # NOTES: least squares gives 1.35-1.37


def test_k_a_approximation_overestimates_the_exact_minimum():
    # with k_a = 1.35 the approximation says 0.672 v at A = v/w, the truth is 2/pi = 0.637 v
    v, w = 8.0, 0.6
    assert amp.velocity_at_amplitude(v / w, v, w, "k_a", 1.35) / v == pytest.approx(0.672, abs=1e-3)


def test_cap_and_law_selection():
    a, capped = amp.amplitude(np.array([8.0, 6.0, 5.0]), 8.0, 0.6, "exact", 1.35, 12.0)
    assert a[0] == 0.0 and np.all(a <= 12.0)
    assert capped.tolist() == [False, False, True]
    with pytest.raises(ValueError, match="unknown amplitude law 'sine'"):
        amp.amplitude(np.array([8.0]), 8.0, 0.6, "sine", 1.35, 12.0)


@pytest.mark.parametrize("law", ["exact", "k_a"])
def test_a_drone_held_at_the_floor_counts_as_capped(law):
    """The floor is the law's own inverse of the cap; its table inverse lands a hair below
    the cap (1e-11 relative on default_8), which used to read as not capped."""
    v, w, cap = 8.0, 0.6, 12.933
    floor = amp.velocity_at_amplitude(cap, v, w, law, 1.35)
    a, capped = amp.amplitude(np.array([floor, floor + 0.05]), v, w, law, 1.35, cap)
    assert capped.tolist() == [True, False]
    assert a[0] == pytest.approx(cap, rel=1e-6)


def test_per_drone_gains_broadcast_through_the_floor():
    """A sweep's batch gives each drone its own cap and speed (guidance.formation.Gains)."""
    v, cap = np.array([8.0, 9.0]), np.array([10.0, 12.0])
    f = amp.velocity_at_amplitude(cap, v, 0.6, "exact", 1.35)
    assert f.shape == (2,)
    assert f[1] == amp.velocity_at_amplitude(12.0, 9.0, 0.6, "exact", 1.35)
