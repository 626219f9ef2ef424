"""Paths as polylines for drawing (ENU metres): the 3D scene and the flight report share them."""

from __future__ import annotations

import math

import numpy as np

from guidance.pathset import LineSpec

LINE_HALF_M = 1500.0  # a line is drawn this far either side of its origin


def path_points(spec, offset_m: float = 0.0, n: int = 128) -> np.ndarray:
    """(n, 3) polyline of a path, offset sideways by ``offset_m`` (left positive)."""
    if isinstance(spec, LineSpec):
        c, s = math.cos(spec.heading_rad), math.sin(spec.heading_rad)
        ox, oy = spec.origin_x_m - s * offset_m, spec.origin_y_m + c * offset_m
        t = np.array([-LINE_HALF_M, LINE_HALF_M])
        return np.stack([ox + c * t, oy + s * t, np.zeros(2)], axis=1)
    a = max(spec.semi_x_m - offset_m * spec.direction, 0.1)
    b = max(spec.semi_y_m - offset_m * spec.direction, 0.1)
    u = np.linspace(0, 2 * np.pi, n)
    c, s = math.cos(spec.rotation_rad), math.sin(spec.rotation_rad)
    x, y = a * np.cos(u), b * np.sin(u)
    return np.stack([spec.center_x_m + c * x - s * y, spec.center_y_m + s * x + c * y,
                     np.zeros(n)], axis=1)
