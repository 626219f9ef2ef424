"""Paths: phi vanishes on f(x), derivatives match finite differences, parameters round-trip."""

import numpy as np
import pytest
from scipy.integrate import quad

from guidance.pathset import EllipseSpec, LineSpec, PathSet

RNG = np.random.default_rng(1)
LINES = [LineSpec(3.0, -2.0, 0.4), LineSpec(0.0, 0.0, -2.5), LineSpec(10.0, 5.0, np.pi / 2)]
ELLIPSES = [EllipseSpec(5.0, -3.0, 80.0, 50.0, 0.3, 1), EllipseSpec(0.0, 0.0, 40.0, 70.0, -1.0, -1),
            EllipseSpec(1.0, 2.0, 60.0, 60.0, 0.0, 1)]
MIXED = LINES + ELLIPSES


def test_line_phi_vanishes_on_printed_parametrisation():
    # NOTES erratum 1: phi = (p_y - b) cos(alpha) - (p_x - a) sin(alpha) vanishes on f(x)
    ps = PathSet(LINES)
    x = RNG.uniform(-500, 500, 3)
    px = np.array([s.origin_x_m + x[i] * np.cos(s.heading_rad) for i, s in enumerate(LINES)])
    py = np.array([s.origin_y_m + x[i] * np.sin(s.heading_rad) for i, s in enumerate(LINES)])
    assert np.allclose(ps.evaluate(px, py).phi, 0.0, atol=1e-10)
    assert np.allclose(ps.parameter(px, py), x)


@pytest.mark.parametrize("specs", [LINES, ELLIPSES, MIXED])
def test_phi_zero_and_parameter_round_trip(specs):
    ps = PathSet(specs)
    x = RNG.uniform(0, 150, len(specs))
    px, py = ps.point(x)
    assert np.allclose(ps.evaluate(px, py).phi, 0.0, atol=1e-9)
    assert np.allclose(ps.parameter(px, py, x_prev=x), x, atol=1e-8)


@pytest.mark.parametrize("specs", [LINES, ELLIPSES, MIXED])
def test_phi_positive_left_and_tangent_is_rotated_gradient(specs):
    ps = PathSet(specs)
    x = RNG.uniform(0, 150, len(specs))
    px, py = ps.point(x)
    tx, ty = ps.tangent(x)
    ev = ps.evaluate(px, py)
    # unit gradient on the path, tangent = E^T grad (direction of travel)
    assert np.allclose(np.hypot(ev.gx, ev.gy), 1.0)
    assert np.allclose(tx, ev.gy) and np.allclose(ty, -ev.gx)
    left = ps.evaluate(px - 0.5 * ty, py + 0.5 * tx).phi
    assert np.all(left > 0.49) and np.all(left < 0.51)  # signed distance to first order
    # the tangent is the derivative of f(x) in arc length
    h = 1e-5
    ax, ay = ps.point(x + h)
    bx, by = ps.point(x - h)
    assert np.allclose((ax - bx) / (2 * h), tx, atol=1e-6)
    assert np.allclose((ay - by) / (2 * h), ty, atol=1e-6)


def test_gradient_and_hessian_match_finite_differences():
    ps = PathSet(ELLIPSES)
    px, py = RNG.uniform(-90, 90, 3), RNG.uniform(-90, 90, 3)
    ev = ps.evaluate(px, py)
    h = 1e-4
    ex, wx = ps.evaluate(px + h, py), ps.evaluate(px - h, py)
    ny, sy = ps.evaluate(px, py + h), ps.evaluate(px, py - h)
    assert np.allclose((ex.phi - wx.phi) / (2 * h), ev.gx, atol=1e-7)
    assert np.allclose((ny.phi - sy.phi) / (2 * h), ev.gy, atol=1e-7)
    assert np.allclose((ex.gx - wx.gx) / (2 * h), ev.hxx, atol=1e-7)
    assert np.allclose((ny.gx - sy.gx) / (2 * h), ev.hxy, atol=1e-7)
    assert np.allclose((ex.gy - wx.gy) / (2 * h), ev.hxy, atol=1e-7)
    assert np.allclose((ny.gy - sy.gy) / (2 * h), ev.hyy, atol=1e-7)


def test_lines_have_no_hessian_and_infinite_period():
    ps = PathSet(LINES)
    assert ps.evaluate(np.zeros(3), np.zeros(3)).hxx is None
    assert not ps.curved and np.all(np.isinf(ps.period_m))


def test_circle_phi_is_first_order_signed_distance():
    ps = PathSet([EllipseSpec(0, 0, 50, 50, 0, 1)])
    r = np.array([49.0])
    assert ps.evaluate(r, np.zeros(1)).phi[0] == pytest.approx((50**2 - 49**2) / (2 * 49))
    assert ps.period_m[0] == pytest.approx(2 * np.pi * 50)


def test_ellipse_perimeter_against_quadrature():
    a, b = 80.0, 50.0
    ref = quad(lambda t: np.hypot(a * np.sin(t), b * np.cos(t)), 0, 2 * np.pi)[0]
    for spec in (EllipseSpec(0, 0, a, b), EllipseSpec(0, 0, b, a)):
        assert PathSet([spec]).period_m[0] == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("direction", [1, -1])
def test_closed_path_parameter_unwraps_lap_after_lap(direction):
    ps = PathSet([EllipseSpec(2.0, 1.0, 70.0, 45.0, 0.7, direction)])
    period = ps.period_m[0]
    x_true = np.linspace(0.0, 3.5 * period, 2000)  # 3.5 laps in small steps
    x = None
    seen = []
    for xt in x_true:
        px, py = ps.point(np.array([xt]))
        x = ps.parameter(px, py, x)
        seen.append(x[0])
    seen = np.array(seen)
    assert np.allclose(seen, x_true - x_true[0] + seen[0], atol=1e-7)
    assert seen[-1] > 3 * period


def test_point_moves_in_direction_of_travel():
    cw = PathSet([EllipseSpec(0, 0, 50, 30, 0, -1)])
    _px, py = cw.point(np.array([1.0]))
    assert py[0] < 0  # clockwise from (a, 0) goes south first


@pytest.mark.parametrize(("a", "b"), [(80.0, 50.0), (50.0, 80.0), (60.0, 60.0)])
def test_ellipse_parameter_zero_is_eccentric_angle_zero(a, b):
    # x = 0 at the end of the rotated x' semi-axis, a quarter perimeter at the end of y'
    rot, c = 0.6, (4.0, -2.0)
    ps = PathSet([EllipseSpec(c[0], c[1], a, b, rot, 1)])
    px, py = ps.point(np.array([0.0]))
    assert px[0] == pytest.approx(c[0] + a * np.cos(rot))
    assert py[0] == pytest.approx(c[1] + a * np.sin(rot))
    quarter = quad(lambda t: np.hypot(a * np.sin(t), b * np.cos(t)), 0, np.pi / 2)[0]
    ex, ey = c[0] - b * np.sin(rot), c[1] + b * np.cos(rot)
    assert ps.parameter(np.array([ex]), np.array([ey]))[0] == pytest.approx(quarter, rel=1e-12)
