r"""Implicit paths phi(p) = 0 with their parametrisation, vectorised over drones.

Every path here follows one convention (NOTES.md erratum 1):

* the plane is local ENU, ``p = (p_x, p_y)`` [m], x east, y north;
* ``phi(p)`` [m] is (to first order) the signed distance to the path, **positive on the left**
  of the direction of travel, so the unit tangent is ``v_T = E^T grad(phi)`` (grad rotated by
  -90 deg) for every path type;
* the path parameter ``x`` [m] is arc length along the direction of travel; on closed paths it
  is *unwrapped* (it keeps growing lap after lap), so the one-period average x_bar of the paper
  (``eq: dot_bar_x``) is meaningful on ellipses too.

Symbols: ``grad`` = grad(phi) (dimensionless), ``hess`` = Hessian of phi [1/m], stored as its
three distinct entries ``(h_xx, h_xy, h_yy)``.

Line (paper Example 1, corrected): origin ``(a, b)`` [m], heading ``alpha`` [rad] measured from
the x axis counter-clockwise (maths convention):
    f(x) = (a + x cos alpha, b + x sin alpha),   phi = (p_y - b) cos alpha - (p_x - a) sin alpha.
The printed ``phi = (p_y - b) sin alpha - (p_x - a) cos alpha`` is Paparazzi's heading-from-north
convention and does not vanish on the printed f(x).

Ellipse: centre ``c`` [m], semi-axes ``a`` along the rotated x' axis and ``b`` along y' [m],
rotation ``rot`` [rad], travel counter-clockwise (``kappa = +1``) or clockwise (``kappa = -1``).
With ``g = (x'/a)^2 + (y'/b)^2 - 1``, ``phi = -kappa g / ||grad g||``: smooth away from the centre,
zero on the ellipse, ``||grad phi|| = 1`` on it, and exactly ``(R^2 - r^2)/(2r)`` (signed distance
to first order) for a circle. The parameter of a point is the arc length of its eccentric angle
``t = atan2(y'/b, x'/a)``, via the incomplete elliptic integral of the second kind
(``scipy.special.ellipeinc``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ellipe, ellipeinc

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class PathEval:
    """phi, grad(phi) and Hessian entries at N positions (Hessian ``None`` for straight paths)."""

    phi: np.ndarray
    gx: np.ndarray
    gy: np.ndarray
    hxx: np.ndarray | None = None
    hxy: np.ndarray | None = None
    hyy: np.ndarray | None = None


class Lines:
    """N straight lines (paper Example 1 with the corrected phi)."""

    curved = False

    def __init__(self, a_m, b_m, alpha_rad) -> None:
        self.a = np.asarray(a_m, float)
        self.b = np.asarray(b_m, float)
        alpha = np.asarray(alpha_rad, float)
        self.cos, self.sin = np.cos(alpha), np.sin(alpha)
        self.period_m = np.full(self.a.shape, np.inf)

    def evaluate(self, px, py) -> PathEval:
        phi = (py - self.b) * self.cos - (px - self.a) * self.sin
        return PathEval(phi, -self.sin, self.cos)

    def parameter(self, px, py, x_prev=None) -> np.ndarray:
        """Signed distance along the line from its origin [m] (never wraps)."""
        return (px - self.a) * self.cos + (py - self.b) * self.sin

    def point(self, x_m) -> tuple[np.ndarray, np.ndarray]:
        return self.a + x_m * self.cos, self.b + x_m * self.sin

    def tangent(self, x_m) -> tuple[np.ndarray, np.ndarray]:
        one = np.ones_like(np.asarray(x_m, float))
        return self.cos * one, self.sin * one


class Ellipses:
    """N ellipses (circles when a = b), closed paths with unwrapped arc-length parameter."""

    curved = True

    def __init__(self, cx_m, cy_m, a_m, b_m, rot_rad, kappa) -> None:
        self.cx, self.cy = np.asarray(cx_m, float), np.asarray(cy_m, float)
        self.a, self.b = np.asarray(a_m, float), np.asarray(b_m, float)
        rot = np.asarray(rot_rad, float)
        self.cr, self.sr = np.cos(rot), np.sin(rot)
        self.kappa = np.asarray(kappa, float)
        # Arc length of eccentric angle t: L(t) = int_0^t sqrt(a^2 sin^2 + b^2 cos^2)
        #   = big [E(t - t0 | m) + E(t0 | m)], m = 1 - (small/big)^2, where t0 = pi/2 when the
        # major axis is x' (the integrand is big sqrt(1 - m cos^2)) and 0 when it is y'.
        big = np.maximum(self.a, self.b)
        self._m = 1.0 - (np.minimum(self.a, self.b) / big) ** 2
        self._big = big
        self._t0 = np.where(self.a >= self.b, np.pi / 2, 0.0)
        self._l0 = ellipeinc(self._t0, self._m)
        self.period_m = 4.0 * big * ellipe(self._m)

    # -- frame helpers ---------------------------------------------------------------------
    def _local(self, px, py):
        dx, dy = px - self.cx, py - self.cy
        return self.cr * dx + self.sr * dy, -self.sr * dx + self.cr * dy

    def _arc(self, t):
        """L(t) for unbounded t (odd, L(t + 2 pi) = L(t) + period)."""
        return self._big * (ellipeinc(t - self._t0, self._m) + self._l0)

    def _arc_rate(self, t):
        return np.sqrt((self.a * np.sin(t)) ** 2 + (self.b * np.cos(t)) ** 2)

    def _angle_of_arc(self, s):
        """Invert L(t) = s by Newton from the mean-radius guess (L' > 0, smooth)."""
        t = s * TWO_PI / self.period_m
        for _ in range(30):
            step = (self._arc(t) - s) / self._arc_rate(t)
            t = t - step
            if np.all(np.abs(step) < 1e-13):
                break
        return t

    # -- path interface --------------------------------------------------------------------
    def evaluate(self, px, py) -> PathEval:
        xl, yl = self._local(px, py)
        ia2, ib2 = 1.0 / self.a**2, 1.0 / self.b**2
        g = xl * xl * ia2 + yl * yl * ib2 - 1.0
        # grad g (local frame); the Hessian of g is diag(2/a^2, 2/b^2)
        nx, ny = 2.0 * xl * ia2, 2.0 * yl * ib2
        hx, hy = 2.0 * ia2, 2.0 * ib2
        s2 = nx * nx + ny * ny
        s = np.sqrt(s2)
        mx, my = hx * nx, hy * ny  # H_g n
        # grad(g/s) = n/s - g H_g n / s^3
        sgn = -self.kappa
        gxl = sgn * (nx / s - g * mx / (s2 * s))
        gyl = sgn * (ny / s - g * my / (s2 * s))
        # Hessian(g/s) = H_g/s - (n m^T + m n^T)/s^3 - g H_g^2/s^3 + 3 g m m^T / s^5
        s3, s5 = s2 * s, s2 * s2 * s
        lxx = hx / s - 2 * nx * mx / s3 - g * hx * hx / s3 + 3 * g * mx * mx / s5
        lyy = hy / s - 2 * ny * my / s3 - g * hy * hy / s3 + 3 * g * my * my / s5
        lxy = -(nx * my + mx * ny) / s3 + 3 * g * mx * my / s5
        # rotate back to the world frame: grad_w = R grad_l, H_w = R H_l R^T
        c, sn = self.cr, self.sr
        gx, gy = c * gxl - sn * gyl, sn * gxl + c * gyl
        hxx = sgn * (c * c * lxx - 2 * c * sn * lxy + sn * sn * lyy)
        hyy = sgn * (sn * sn * lxx + 2 * c * sn * lxy + c * c * lyy)
        hxy = sgn * (c * sn * (lxx - lyy) + (c * c - sn * sn) * lxy)
        return PathEval(sgn * g / s, gx, gy, hxx, hxy, hyy)

    def parameter(self, px, py, x_prev=None) -> np.ndarray:
        """Arc length of the eccentric angle, in the direction of travel, unwrapped near x_prev."""
        xl, yl = self._local(px, py)
        t = self.kappa * np.arctan2(yl / self.b, xl / self.a)
        s = self._arc(t)  # L is odd, so this is the arc length travelled in either sense
        if x_prev is None:
            return np.mod(s, self.period_m)
        return s + self.period_m * np.round((x_prev - s) / self.period_m)

    def point(self, x_m) -> tuple[np.ndarray, np.ndarray]:
        t = self.kappa * self._angle_of_arc(np.asarray(x_m, float))
        xl, yl = self.a * np.cos(t), self.b * np.sin(t)
        return self.cx + self.cr * xl - self.sr * yl, self.cy + self.sr * xl + self.cr * yl

    def tangent(self, x_m) -> tuple[np.ndarray, np.ndarray]:
        t = self.kappa * self._angle_of_arc(np.asarray(x_m, float))
        tx, ty = -self.a * np.sin(t) * self.kappa, self.b * np.cos(t) * self.kappa
        n = np.hypot(tx, ty)
        tx, ty = tx / n, ty / n
        return self.cr * tx - self.sr * ty, self.sr * tx + self.cr * ty
