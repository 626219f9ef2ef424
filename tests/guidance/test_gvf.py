"""IK-GVF: speed, continuity, derivative, the frame form, and a per-drone version of the paper."""

import math

import numpy as np
import pytest

from guidance.gvf import guiding_field, heading_controller, turn_rate
from guidance.pathset import EllipseSpec, LineSpec, PathSet

V = 8.0
RNG = np.random.default_rng(7)
SETS = {
    "lines": PathSet([LineSpec(0, 0, 0.3), LineSpec(5, 5, 2.0)] * 10),
    "ellipses": PathSet([EllipseSpec(0, 0, 80, 50, 0.4, 1), EllipseSpec(3, 1, 60, 60, 0, -1)] * 10),
}


def _state(n, spread=60.0):
    px, py = RNG.uniform(-spread, spread, n), RNG.uniform(-spread, spread, n)
    vx, vy = RNG.normal(0, V, n), RNG.normal(0, V, n)
    g, gd, gdd = RNG.normal(0, 6, n), RNG.normal(0, 3, n), RNG.normal(0, 2, n)
    return px, py, vx, vy, g, gd, gdd


@pytest.mark.parametrize("name", SETS)
def test_field_has_speed_v_everywhere(name):
    ps = SETS[name]
    px, py, vx, vy, g, gd, gdd = _state(ps.n, 150.0)
    f = guiding_field(ps.evaluate(px, py), vx, vy, g, gd, gdd, 0.18, V)
    assert np.allclose(np.hypot(f.fx, f.fy), V)
    assert 0 < f.inside.sum() < ps.n  # both branches exercised


def test_field_is_continuous_across_omega_b_boundary():
    # walk across the boundary ||beta|| = v along the normal of a line, with gamma != 0
    ps = PathSet([LineSpec(0, 0, 0)])
    gamma, gamma_dot = 5.0, 1.5
    # inside iff |u_phi| < v with u_phi = gamma_dot - k_e (phi - gamma): boundary at phi_b
    k_e = 0.18
    phi_b = gamma + (gamma_dot + V) / k_e
    ys = np.linspace(phi_b - 1e-3, phi_b + 1e-3, 201)
    ev = ps.evaluate(np.zeros_like(ys), ys)  # heading 0: phi = p_y
    f = guiding_field(ev, 0 * ys, 0 * ys, gamma + 0 * ys, gamma_dot + 0 * ys, 0 * ys, k_e, V)
    assert f.inside.any() and not f.inside.all()
    jumps = np.hypot(np.diff(f.fx), np.diff(f.fy))
    assert jumps.max() < 0.05  # a jump would be O(v) (the authors' f_2 drops gamma: erratum 7)


@pytest.mark.parametrize("name", SETS)
def test_f_dot_matches_finite_difference_along_motion(name):
    ps = SETS[name]
    px, py, vx, vy, g, gd, gdd = _state(ps.n)
    gddd = RNG.normal(0, 1, ps.n)
    f0 = guiding_field(ps.evaluate(px, py), vx, vy, g, gd, gdd, 0.18, V)
    h = 1e-6

    def at(s):
        return guiding_field(ps.evaluate(px + s * vx, py + s * vy), vx, vy, g + s * gd,
                             gd + s * gdd, gdd + s * gddd, 0.18, V)
    a, b = at(h), at(-h)
    fd_x, fd_y = (a.fx - b.fx) / (2 * h), (a.fy - b.fy) / (2 * h)
    smooth = f0.inside == a.inside
    smooth &= a.inside == b.inside
    ok = smooth & (np.abs(np.hypot(fd_x, fd_y)) < 1e3)
    assert ok.sum() > ps.n // 2
    assert np.allclose(f0.fdx[ok], fd_x[ok], rtol=1e-4, atol=1e-4)
    assert np.allclose(f0.fdy[ok], fd_y[ok], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("name", SETS)
def test_frame_form_equals_cartesian_heading_controller(name):
    ps = SETS[name]
    px, py, vx, vy, g, gd, gdd = _state(ps.n, 120.0)
    ev = ps.evaluate(px, py)
    ref = heading_controller(guiding_field(ev, vx, vy, g, gd, gdd, 0.18, V), vx, vy, 1.0, V)
    omega, inside = turn_rate(ev, vx, vy, g, gd, gdd, 0.18, 1.0, V)
    assert 0 < inside.sum() < ps.n
    assert np.allclose(omega, ref, atol=1e-12)
    clipped, _ = turn_rate(ev, vx, vy, g, gd, gdd, 0.18, 1.0, V, omega_max=0.3)
    assert np.all(np.abs(clipped) <= 0.3) and np.allclose(clipped, np.clip(ref, -0.3, 0.3))


def _paper_line_omega(p, pdot, a, b, alpha, gamma, gamma_dot, gamma_ddot, k_e, k_n, v):
    """One drone, scalar maths straight from the paper (line path, H = 0)."""
    phi = (p[1] - b) * math.cos(alpha) - (p[0] - a) * math.sin(alpha)
    grad = (-math.sin(alpha), math.cos(alpha))
    n2 = grad[0] ** 2 + grad[1] ** 2
    u = -k_e * (phi - gamma) + gamma_dot  # dot_phi
    beta = (grad[0] / n2 * u, grad[1] / n2 * u)
    phi_dot = grad[0] * pdot[0] + grad[1] * pdot[1]
    u_dot = -k_e * (phi_dot - gamma_dot) + gamma_ddot
    beta_dot = (grad[0] / n2 * u_dot, grad[1] / n2 * u_dot)
    vt = (grad[1], -grad[0])
    nvt = math.hypot(*vt)
    vt_hat = (vt[0] / nvt, vt[1] / nvt)
    nb = math.hypot(*beta)
    if nb < v:  # f_1
        al = math.sqrt(v * v - nb * nb)
        al_dot = -(beta[0] * beta_dot[0] + beta[1] * beta_dot[1]) / max(al, 0.05 * v)
        f = (al * vt_hat[0] + beta[0], al * vt_hat[1] + beta[1])
        fd = (al_dot * vt_hat[0] + beta_dot[0], al_dot * vt_hat[1] + beta_dot[1])
    else:  # f_2
        f = (v * beta[0] / nb, v * beta[1] / nb)
        bb = (beta[0] * beta_dot[0] + beta[1] * beta_dot[1]) / nb**3
        fd = (v * (beta_dot[0] / nb - beta[0] * bb), v * (beta_dot[1] / nb - beta[1] * bb))
    xi = (f[1] / v**2, -f[0] / v**2)  # f^T E / v^2 with E = [[0, -1], [1, 0]]
    return k_n * (xi[0] * pdot[0] + xi[1] * pdot[1]) - (xi[0] * fd[0] + xi[1] * fd[1])


def test_vectorised_turn_rate_matches_per_drone_paper_version():
    n = 40
    a, b, al = RNG.uniform(-20, 20, n), RNG.uniform(-20, 20, n), RNG.uniform(-np.pi, np.pi, n)
    ps = PathSet([LineSpec(a[i], b[i], al[i]) for i in range(n)])
    px, py, vx, vy, g, gd, gdd = _state(n, 100.0)
    omega, _ = turn_rate(ps.evaluate(px, py), vx, vy, g, gd, gdd, 0.18, 1.0, V)
    ref = [_paper_line_omega((px[i], py[i]), (vx[i], vy[i]), a[i], b[i], al[i], g[i], gd[i],
                             gdd[i], 0.18, 1.0, V) for i in range(n)]
    assert np.allclose(omega, ref, atol=1e-12)


def test_ideal_tracking_makes_phi_follow_gamma():
    # p_dot = f exactly (ideal heading tracking): phi - gamma decays at k_e (dot_phi)
    ps = PathSet([LineSpec(0, 0, 0.2)])
    k_e, w, amp = 0.5, 0.6, 6.0
    px, py = np.array([0.0]), np.array([25.0])
    dt = 0.001
    for k in range(int(40 / dt)):
        t = k * dt
        g = amp * math.sin(w * t)
        gd = amp * w * math.cos(w * t)
        f = guiding_field(ps.evaluate(px, py), 0 * px, 0 * px, np.array([g]), np.array([gd]),
                          np.array([-w * w * g]), k_e, V)
        px, py = px + dt * f.fx, py + dt * f.fy
    t = int(40 / dt) * dt
    assert ps.evaluate(px, py).phi[0] == pytest.approx(amp * math.sin(w * t), abs=2e-2)
