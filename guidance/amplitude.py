r"""Amplitude laws: the amplitude A [m] that makes a drone average x_bar_dot_d [m/s].

Symbols: ``v`` [m/s] nominal speed, ``w`` [rad/s] oscillation frequency, ``k_a`` [1] the paper's
fitted gain, ``a`` [m] amplitude, ``m = (a w / v)^2`` [1] the elliptic parameter.

Under ideal tracking (phi = gamma = A sin(w t)) the path speed is
``x_dot = sqrt(v^2 - A^2 w^2 cos^2(w t))`` (``eq: xidot``), whose average over one period is
exactly (NOTES.md erratum 4; the printed ``eq: dot_bar_x`` is garbled):

.. math:: \dot{\bar x} = \frac{2v}{\pi} E\!\left(m\right),\qquad m = (A w / v)^2

with E the complete elliptic integral of the second kind (``scipy.special.ellipe``). It
depends on A w / v only, and its minimum, at A = v/w, is 2v/pi.

Two selectable laws map x_bar_dot_d to A:

* ``k_a`` (paper ``A_i``): A = k_a sqrt(v^2 - x_bar_dot_d^2) / w, with
  ``epsilon`` = v sqrt(k_a^2 - 1)/k_a the velocity at which A = v/w;
* ``exact``: the inverse of the elliptic average (dense table), epsilon = 2v/pi.

Both are then capped at ``a_max <= v/w``.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ellipe

AMPLITUDE_LAWS = ("k_a", "exact")
CAP_RTOL = 1e-6  # relative: an amplitude this close below its cap is at the cap


def average_velocity(a, v: float, w: float) -> np.ndarray:
    """Exact one-period average path speed [m/s] for amplitude ``a`` [m] (erratum 4)."""
    m = np.clip((np.asarray(a, float) * w / v) ** 2, 0.0, 1.0)
    return 2.0 * v / np.pi * ellipe(m)


def amplitude_k_a(x_bar_dot_d, v: float, w: float, k_a: float) -> np.ndarray:
    """Paper ``A_i``: A = k_a sqrt(v^2 - x_bar_dot_d^2) / w  [m]."""
    xd = np.minimum(x_bar_dot_d, v)
    return k_a * np.sqrt(v * v - xd * xd) / w


def epsilon_k_a(v: float, k_a: float) -> float:
    """Paper ``epsilon``: the x_bar_dot_d at which the k_a law asks A = v/w [m/s]."""
    return v * np.sqrt(k_a * k_a - 1.0) / k_a


# Table of E(m) on a grid dense near m = 1, where E is steep in m. Linear interpolation of
# its inverse gives A to better than 1e-8 v/w over the whole range (checked against
# scipy.special.ellipe in the tests), with no root finding at run time.
_M_GRID = 1.0 - np.linspace(1.0, 0.0, 65537) ** 2
_E_REV = np.ascontiguousarray(ellipe(_M_GRID)[::-1])  # increasing 1 .. pi/2; contiguous, or
# np.interp copies the whole table on every call
_M_REV = np.ascontiguousarray(_M_GRID[::-1])
EXACT_TABLE = (_E_REV, _M_REV)  # (E(m), m) for np.interp: the exact law's inverse


def amplitude_exact(x_bar_dot_d, v: float, w: float) -> np.ndarray:
    """Exact inverse of the elliptic average: A with (2v/pi) E((A w/v)^2) = x_bar_dot_d [m]."""
    return exact_from_table(np.asarray(x_bar_dot_d, float), v, w, *EXACT_TABLE)


def exact_from_table(x_bar_dot_d, v, w, e_rev, m_rev):
    """``amplitude_exact`` with the inverse table passed in (``EXACT_TABLE``: E(m) and m,
    increasing), as a kernel takes it (``guidance.kernels``)."""
    q = x_bar_dot_d * np.pi / (2.0 * v)
    return np.sqrt(np.interp(q, e_rev, m_rev)) * v / w


def capped_exact(x_bar_dot_d, v, w, a_max, e_rev, m_rev):
    """``amplitude`` for the ``exact`` law: (A_d, at the cap). A kernel."""
    return cap_amplitude(exact_from_table(x_bar_dot_d, v, w, e_rev, m_rev), a_max)


def epsilon_exact(v: float) -> float:
    """Smallest average speed any amplitude up to v/w can give: 2v/pi [m/s]."""
    return 2.0 * v / np.pi


def amplitude(x_bar_dot_d, v: float, w: float, law: str, k_a: float, a_max: float):
    """Desired amplitude A_d [m] by the selected law, capped at ``a_max``; also the cap mask."""
    if law == "k_a":
        a = amplitude_k_a(x_bar_dot_d, v, w, k_a)
    elif law == "exact":
        a = amplitude_exact(x_bar_dot_d, v, w)
    else:
        raise ValueError(f"unknown amplitude law {law!r}; expected one of {AMPLITUDE_LAWS}")
    return cap_amplitude(a, a_max)


def capped_k_a(x_bar_dot_d, v, w, k_a, a_max):
    """``amplitude`` for the ``k_a`` law: (A_d, at the cap). A kernel (``guidance.kernels``)."""
    return cap_amplitude(amplitude_k_a(x_bar_dot_d, v, w, k_a), a_max)


def cap_amplitude(a, a_max):
    """(min(A, a_max), at the cap) [m]. At the cap within the inverse table's accuracy
    (1e-8 v/w): a drone held at the law's floor, whose inverse is the cap itself, counts."""
    return np.minimum(a, a_max), a >= a_max * (1.0 - CAP_RTOL)


def velocity_at_amplitude(a, v, w, law: str, k_a):
    """The x_bar_dot_d at which the law asks amplitude ``a``: the law's own inverse [m/s]
    (a float for scalar arguments, per drone for arrays: a sweep's per-drone gains)."""
    if law == "k_a":
        out = np.sqrt(np.maximum(v * v - (a * w / k_a) ** 2, 0.0))
    else:
        out = average_velocity(a, v, w)
    return float(out) if np.ndim(out) == 0 else out


def fit_k_a(v: float, w: float, n: int = 201) -> float:
    """Least-squares k_a of ``A_i`` against the exact average over A w/v in [0, 1]."""
    a = np.linspace(0.0, v / w, n)
    xd = average_velocity(a, v, w)
    basis = np.sqrt(np.maximum(v * v - xd * xd, 0.0)) / w
    return float(basis @ a / (basis @ basis))
