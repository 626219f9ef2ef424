"""Mixed path sets: every drone's own path, lines and ellipses in one vectorised object, agree
with each path evaluated alone and with closed forms."""

import math

import numpy as np

from guidance.pathset import EllipseSpec, LineSpec, PathSet

SPECS = [LineSpec(0.0, 0.0, 0.0), EllipseSpec(100.0, 50.0, 80.0, 80.0),
         LineSpec(10.0, -20.0, math.pi / 2), EllipseSpec(0.0, 0.0, 120.0, 60.0, 0.3, -1)]


def test_a_mixed_set_agrees_with_each_path_alone():
    mixed = PathSet(SPECS)
    px, py = np.array([5.0, 190.0, 30.0, 50.0]), np.array([3.0, 60.0, 40.0, 20.0])
    ev, x = mixed.evaluate(px, py), mixed.parameter(px, py)
    for k, s in enumerate(SPECS):
        alone = PathSet([s])
        one = alone.evaluate(px[k:k + 1], py[k:k + 1])
        assert math.isclose(ev.phi[k], one.phi[0], abs_tol=1e-12)
        assert math.isclose(x[k], alone.parameter(px[k:k + 1], py[k:k + 1])[0], abs_tol=1e-12)
    assert mixed.curved and not PathSet(SPECS[::2]).curved


def test_points_lie_on_their_paths_and_tangents_are_unit():
    ps = PathSet(SPECS)
    for x in (0.0, 37.5, 400.0):
        px, py = ps.point(x)
        assert np.allclose(ps.evaluate(px, py).phi, 0.0, atol=1e-9)
        tx, ty = ps.tangent(x)
        assert np.allclose(tx * tx + ty * ty, 1.0)


def test_closed_forms_a_line_and_a_circle():
    ps = PathSet([LineSpec(0.0, 0.0, 0.0), EllipseSpec(0.0, 0.0, 50.0, 50.0)])
    px, py = ps.point(np.array([30.0, 0.0]))
    assert np.allclose([px[0], py[0]], [30.0, 0.0])  # along east
    assert np.allclose(np.hypot(px[1], py[1]), 50.0)
    assert np.isinf(ps.period_m[0]) or ps.period_m[0] > 1e9  # a line never closes
    assert math.isclose(ps.period_m[1], 2 * math.pi * 50.0, rel_tol=1e-9)
