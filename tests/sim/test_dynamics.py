"""The fixed-wing unicycle: closed forms, wind, the turn-rate limit, determinism."""

import numpy as np
import pytest

from sim.dynamics import Unicycles, Wind


def _still(n):
    return Wind(n, 0.0, 0.0, 0.0, 3.0, np.random.default_rng(0))


@pytest.mark.parametrize(("integrator", "dt", "tol"), [("rk4", 0.05, 1e-7), ("euler", 0.001, 0.05)])
def test_constant_turn_rate_draws_a_circle_of_radius_v_over_omega(integrator, dt, tol):
    v = np.array([8.0, 16.0, 12.0])
    omega = np.array([0.2, -0.4, 0.6])
    u = Unicycles(np.zeros(3), np.zeros(3), np.zeros(3), v, _still(3), integrator=integrator)
    radius = v / np.abs(omega)
    centre_y = np.sign(omega) * radius  # starts heading east at the origin
    for _ in range(int(60 / dt)):
        u.step(omega, dt)
        assert np.allclose(np.hypot(u.px, u.py - centre_y), radius, atol=tol * radius)


def test_steady_wind_drifts_the_track():
    w = Wind(1, 3.0, -1.0, 0.0, 3.0, np.random.default_rng(0))
    u = Unicycles([0.0], [0.0], [np.pi / 2], 10.0, w)
    for _ in range(1000):
        u.step(np.zeros(1), 0.01)
    assert u.px[0] == pytest.approx(30.0) and u.py[0] == pytest.approx(90.0)
    assert np.allclose(u.velocity(), ([3.0], [9.0]))


def test_turn_rate_is_clipped_to_plant_limit():
    u = Unicycles([0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 8.0, _still(2), omega_limit=0.5)
    u.step(np.array([2.0, -0.1]), 1.0)
    assert u.theta.tolist() == [0.5, -0.1]
    assert u.saturated.tolist() == [True, False]


def test_gusts_are_deterministic_from_seed_and_have_set_spread():
    def run(seed, per_drone):
        w = Wind(4, 0.0, 0.0, 1.5, 2.0, np.random.default_rng(seed), per_drone)
        out = []
        for _ in range(20000):
            w.step(0.05)
            out.append(np.array(w.wx))
        return np.array(out)
    a, b = run(3, True), run(3, True)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, run(4, True))
    assert a.std() == pytest.approx(1.5, rel=0.1)
    shared = run(3, False)
    assert np.all(shared == shared[:, :1])  # one gust for the formation


def test_unknown_integrator_is_refused():
    with pytest.raises(ValueError, match="unknown integrator 'midpoint'"):
        Unicycles([0.0], [0.0], [0.0], 8.0, _still(1), integrator="midpoint")


def test_the_step_angles_cos_is_libms_within_an_ulp_where_the_turn_limit_bounds_it():
    from sim.dynamics import SERIES_MAX_RAD, turn_trig

    a = np.linspace(-0.02, 0.02, 200001)  # 2 rad/s over a half step of 0.02 s
    assert SERIES_MAX_RAD >= 0.02  # so sin here is the series
    c, s = turn_trig(a, 0.02)
    assert np.max(np.abs(c - np.cos(a))) <= 2.3e-16
    assert np.all(np.abs(s - np.sin(a)) <= np.spacing(np.abs(np.sin(a))))  # one ulp
    c, s = turn_trig(a, 0.5)  # beyond the series: libm's sin, cos from it
    assert np.array_equal(s, np.sin(a)) and np.max(np.abs(c - np.cos(a))) <= 2.3e-16
    wide = np.array([3.0, -2.5, 0.1])  # no bound: cos may be negative, libm's throughout
    assert np.array_equal(turn_trig(wide, None)[0], np.cos(wide))


def test_a_drones_step_does_not_depend_on_the_others_flown_beside_it():
    """A batch is bit-equal to its runs flown alone: the same arithmetic at every size."""
    rng = np.random.default_rng(2)
    th, om = rng.uniform(-3, 3, 50), rng.uniform(-2, 2, 50)
    many = Unicycles(np.zeros(50), np.zeros(50), th, 8.0, _still(50), integrator="rk4")
    one = Unicycles([0.0], [0.0], th[:1], 8.0, _still(1), integrator="rk4")
    for _ in range(2000):
        many.step(om, 0.01)
        one.step(om[:1], 0.01)
    assert (one.px[0], one.py[0], one.theta[0]) == (many.px[0], many.py[0], many.theta[0])


def test_a_long_flight_keeps_the_carried_heading_on_theta():
    u = Unicycles(np.zeros(2), np.zeros(2), [0.3, -2.0], 8.0, _still(2), integrator="rk4")
    omega = np.array([0.37, -0.61])
    for _ in range(5000):  # across several re-syncs from theta
        u.step(omega, 0.01)
        c, s = u._heading()
    assert np.allclose(c, np.cos(u.theta), atol=1e-12) and np.allclose(s, np.sin(u.theta),
                                                                       atol=1e-12)
    assert np.allclose(u.velocity(), (8.0 * np.cos(u.theta), 8.0 * np.sin(u.theta)), atol=1e-11)
