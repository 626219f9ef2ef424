r"""Inverse-kinematics guiding vector field with oscillation, and the heading controller.

Symbols (all arrays of shape (N,), one entry per drone):

* ``phi`` [m] level-set error of the drone's own path, ``grad`` its gradient, ``H`` its
  Hessian [1/m];
* ``gamma`` [m], ``gamma_dot`` [m/s], ``gamma_ddot`` [m/s^2] the oscillation (``gamma_eq``,
  ``dotgamma``);
* ``k_e`` [1/s] convergence gain, ``k_n`` [rad/s] alignment gain, ``v`` [m/s] nominal speed;
* ``u_phi`` [m/s] virtual input, ``zeta = grad/||grad||^2`` [1], ``beta = zeta u_phi`` [m/s];
* ``f`` [m/s] the field, ``f_dot`` [m/s^2] its derivative along the motion ``p_dot`` [m/s];
* ``omega`` [rad/s] heading-rate command.

Equations (paper labels):

* ``dot_phi``: u_phi = -k_e (phi - gamma) + gamma_dot;
* ``gvf``/``f_1``: inside Omega_b (||beta|| < v), f = alpha v_T/||v_T|| + beta with
  alpha = sqrt(v^2 - ||beta||^2) (printed without the square, NOTES.md erratum 2);
* ``f_2``: outside, f = v beta/||beta||. Both branches use the same beta, which includes gamma,
  so the field is continuous across the boundary (erratum 7: the authors' code drops gamma here);
* ``heading_controller``: omega = (f x f_dot)/v^2 - k_n (f x p_dot)/v^2, with
  a x b = a_x b_y - a_y b_x.

The derivative f_dot is derived here rather than copied from the paper (whose printed zeta_dot is
garbled): n_dot = H p_dot, zeta_dot = n_dot/||n||^2 - 2 n (n . n_dot)/||n||^4,
u_phi_dot = -k_e (phi_dot - gamma_dot) + gamma_ddot, beta_dot = zeta_dot u_phi + zeta u_phi_dot,
d(v_T/||v_T||)/dt = v_T_dot/||v_T|| - v_T (v_T . v_T_dot)/||v_T||^3 (erratum 8),
alpha_dot = -(beta . beta_dot)/alpha. gamma_ddot carries the A_dot and A_ddot terms (erratum 6),
see ``guidance.oscillation``. alpha_dot is evaluated with alpha floored at ``ALPHA_FLOOR`` v:
at the boundary the angle of f from the tangent, asin(||beta||/v), has an unbounded derivative
(one-step turn-rate spikes of >100 rad/s were seen with a floor of 1e-3 v). The floor changes
f_dot only within 3 deg of the normal, where the field is continuous but not differentiable.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from guidance.oscillation import filter_step, oscillation
from guidance.paths import PathEval

ALPHA_FLOOR = 0.05  # fraction of v: alpha_dot is evaluated at alpha >= 0.05 v (see docstring)


class Field(NamedTuple):
    fx: np.ndarray
    fy: np.ndarray
    fdx: np.ndarray
    fdy: np.ndarray
    inside: np.ndarray  # bool: in Omega_b (||beta|| < v)


def guiding_field(ev: PathEval, vx, vy, gamma, gamma_dot, gamma_ddot, k_e: float,
                  v: float) -> Field:
    """IK-GVF ``gvf``/``f_1``/``f_2`` and its time derivative along ``p_dot = (vx, vy)``."""
    gx, gy = ev.gx, ev.gy
    u_phi = gamma_dot - k_e * (ev.phi - gamma)
    phi_dot = gx * vx + gy * vy
    u_phi_dot = gamma_ddot - k_e * (phi_dot - gamma_dot)
    n2 = gx * gx + gy * gy
    inv_n2 = 1.0 / n2
    zx, zy = gx * inv_n2, gy * inv_n2
    bx, by = zx * u_phi, zy * u_phi
    inv_n = np.sqrt(inv_n2)
    tx, ty = gy * inv_n, -gx * inv_n  # unit tangent v_T/||v_T||, v_T = E^T grad
    if ev.hxx is None:  # straight path: H = 0, so zeta and v_T are constant along the motion
        bdx, bdy = zx * u_phi_dot, zy * u_phi_dot
        tdx = tdy = 0.0
    else:
        ndx = ev.hxx * vx + ev.hxy * vy
        ndy = ev.hxy * vx + ev.hyy * vy
        dot_nn = (gx * ndx + gy * ndy) * inv_n2
        zdx = (ndx - 2.0 * gx * dot_nn) * inv_n2
        zdy = (ndy - 2.0 * gy * dot_nn) * inv_n2
        bdx = zdx * u_phi + zx * u_phi_dot
        bdy = zdy * u_phi + zy * u_phi_dot
        # v_T_dot = E^T n_dot = (ndy, -ndx); project out the tangent, divide by ||v_T||
        vtx, vty = ndy * inv_n, -ndx * inv_n
        along = tx * vtx + ty * vty
        tdx, tdy = vtx - tx * along, vty - ty * along
    b2 = bx * bx + by * by
    v2 = v * v
    inside = b2 < v2
    alpha = np.sqrt(np.maximum(v2 - b2, 0.0))
    alpha_dot = -(bx * bdx + by * bdy) / np.maximum(alpha, ALPHA_FLOOR * v)
    fx = alpha * tx + bx
    fy = alpha * ty + by
    fdx = alpha_dot * tx + alpha * tdx + bdx
    fdy = alpha_dot * ty + alpha * tdy + bdy
    if not inside.all():  # outer branch f_2 (beta != 0 there since ||beta|| >= v)
        bn = np.sqrt(np.maximum(b2, 1e-300))
        ux, uy = bx / bn, by / bn
        ub = ux * bdx + uy * bdy
        fx = np.where(inside, fx, v * ux)
        fy = np.where(inside, fy, v * uy)
        fdx = np.where(inside, fdx, v * (bdx - ux * ub) / bn)
        fdy = np.where(inside, fdy, v * (bdy - uy * ub) / bn)
    return Field(fx, fy, fdx, fdy, inside)


def heading_controller(field: Field, vx, vy, k_n: float, v: float,
                       omega_max: float | None = None) -> np.ndarray:
    r"""Heading-rate command, paper ``heading_controller`` [rad/s].

    .. math:: \omega = \frac{f\times\dot f}{v^2} - k_n\,\frac{f\times\dot p}{v^2}

    ``omega_max`` [rad/s], when given, clips |omega| (a bank-angle limit; the paper has none).
    """
    fx, fy = field.fx, field.fy
    omega = ((fx * field.fdy - fy * field.fdx) - k_n * (fx * vy - fy * vx)) / (v * v)
    if omega_max is not None:
        omega = np.minimum(np.maximum(omega, -omega_max), omega_max)
    return omega


def turn_rate(ev: PathEval, vx, vy, gamma, gamma_dot, gamma_ddot, k_e: float, k_n: float,
              v: float, omega_max: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    r"""``heading_controller`` applied to the ``gvf`` field, written in the path's own frame.

    Same omega as ``heading_controller(guiding_field(...))`` (a test holds them equal), in a
    third of the operations. With s = ||grad phi||, n = grad phi / s, t = E^T n, b = u_phi / s
    the field is f = alpha t + b n (inside) or v sgn(b) n (outside), and, since n and t turn
    together at rho = -t . (H p_dot) / s,

    .. math:: \frac{f\times\dot f}{v^2} = \frac{\dot b}{\alpha} + \rho \;(\text{inside}),
              \qquad \rho \;(\text{outside}),

    .. math:: f\times\dot p = \alpha\,(n\cdot\dot p) - b\,(t\cdot\dot p)\;(\text{inside}),
              \qquad -v\,\mathrm{sgn}(b)\,(t\cdot\dot p)\;(\text{outside}),

    with b_dot = u_phi_dot / s - u_phi (n . H p_dot) / s^2. Returns (omega [rad/s], inside).
    The arithmetic is ``turn_rate_kernel``'s."""
    return turn_rate_kernel(ev.phi, ev.gx, ev.gy, ev.hxx, ev.hxy, ev.hyy, vx, vy, gamma,
                            gamma_dot, gamma_ddot, k_e, k_n, v, omega_max)


def turn_rate_kernel(phi, gx, gy, hxx, hxy, hyy, vx, vy, gamma, gamma_dot, gamma_ddot, k_e,
                     k_n, v, omega_max):
    """``turn_rate`` on the PathEval's arrays (``hxx``, ``hxy``, ``hyy`` None on straight
    paths): a kernel (``guidance.kernels``), so ``rho`` exists only where the path curves."""
    pn = gx * vx + gy * vy  # = phi_dot = s (n . p_dot)
    pt = gy * vx - gx * vy  # = s (t . p_dot)
    u = gamma_dot - k_e * (phi - gamma)
    u_dot = gamma_ddot - k_e * (pn - gamma_dot)
    if hxx is None:  # ||grad phi|| = 1 on lines, frame fixed
        b, b_dot = u, u_dot
    else:
        inv_s = 1.0 / np.sqrt(gx * gx + gy * gy)
        hx = hxx * vx + hxy * vy
        hy = hxy * vx + hyy * vy
        inv_s2 = inv_s * inv_s
        h_n = (gx * hx + gy * hy) * inv_s
        rho = -(gy * hx - gx * hy) * inv_s2
        b = u * inv_s
        b_dot = (u_dot - u * h_n * inv_s) * inv_s
        pn = pn * inv_s
        pt = pt * inv_s
    b2 = b * b
    inside = b2 < v * v
    alpha = np.sqrt(np.maximum(v * v - b2, 0.0))
    k = k_n / (v * v)
    omega = b_dot / np.maximum(alpha, ALPHA_FLOOR * v) - k * (alpha * pn - b * pt)
    if hxx is not None:
        omega = omega + rho
    if not inside.all():
        out = k * v * np.sign(b) * pt
        if hxx is not None:
            out = out + rho
        omega = np.where(inside, omega, out)
    if omega_max is not None:
        omega = np.minimum(np.maximum(omega, -omega_max), omega_max)
    return omega, inside


def steer(a_d, a, a_dot, a_ddot, w_f, dt_s: float, decay: float, w: float, t_s: float, phi,
          gx, gy, hxx, hxy, hyy, vx, vy, k_e, k_n, v, omega_max, gamma):
    """One tick from the desired amplitude ``a_d`` [m] to the turn rate: the amplitude filter
    steps (``a``, ``a_dot``, ``a_ddot`` in place), gamma follows (``gamma_eq``, written into
    ``gamma``), then ``turn_rate_kernel``. Returns (omega [rad/s], inside). A kernel
    (``guidance.kernels``): one call where three would each pay to return their arrays."""
    filter_step(a, a_dot, a_ddot, a_d, w_f, dt_s, decay)
    g, g_dot, g_ddot = oscillation(a, a_dot, a_ddot, w, t_s)
    gamma[:] = g
    return turn_rate_kernel(phi, gx, gy, hxx, hxy, hyy, vx, vy, g, g_dot, g_ddot, k_e, k_n,
                            v, omega_max)
