"""A formation's paths: one vectorised object over N drones whose paths may mix types.

Each path type (``Lines``, ``Ellipses``) is evaluated once for all drones of that type; with a
single type (the common case) results are returned as they are, without any scatter.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from guidance.paths import Ellipses, Lines, PathEval


@dataclass(frozen=True)
class LineSpec:
    """Straight line: origin [m] and heading [rad] from the x (east) axis, counter-clockwise."""

    origin_x_m: float
    origin_y_m: float
    heading_rad: float


@dataclass(frozen=True)
class EllipseSpec:
    """Ellipse: centre [m], semi-axes [m], rotation [rad], direction +1 = counter-clockwise."""

    center_x_m: float
    center_y_m: float
    semi_x_m: float
    semi_y_m: float
    rotation_rad: float = 0.0
    direction: int = 1


PathSpec = LineSpec | EllipseSpec


class PathSet:
    """The paths of N drones; index i is drone i of the formation (not its sysid)."""

    def __init__(self, specs: Sequence[PathSpec]) -> None:
        self.n = len(specs)
        self.specs = tuple(specs)
        groups: list[tuple[np.ndarray, Lines | Ellipses]] = []
        line_idx = np.array([i for i, s in enumerate(specs) if isinstance(s, LineSpec)], int)
        ell_idx = np.array([i for i, s in enumerate(specs) if isinstance(s, EllipseSpec)], int)
        if line_idx.size:
            ls = [specs[i] for i in line_idx]
            groups.append((line_idx, Lines([s.origin_x_m for s in ls], [s.origin_y_m for s in ls],
                                           [s.heading_rad for s in ls])))
        if ell_idx.size:
            es = [specs[i] for i in ell_idx]
            groups.append((ell_idx, Ellipses(
                [s.center_x_m for s in es], [s.center_y_m for s in es],
                [s.semi_x_m for s in es], [s.semi_y_m for s in es],
                [s.rotation_rad for s in es], [float(s.direction) for s in es])))
        self._groups = groups
        self._single = groups[0][1] if len(groups) == 1 else None
        self.curved = any(g.curved for _, g in groups)
        self.period_m = self._gather(lambda g, idx: g.period_m)

    def _gather(self, fn) -> np.ndarray:
        out = np.empty(self.n)
        for idx, g in self._groups:
            out[idx] = fn(g, idx)
        return out

    def evaluate(self, px: np.ndarray, py: np.ndarray) -> PathEval:
        """phi [m], grad phi, Hessian [1/m] at the drones' positions (paper ``phip``)."""
        if self._single is not None:
            return self._single.evaluate(px, py)
        phi, gx, gy = np.empty(self.n), np.empty(self.n), np.empty(self.n)
        hxx, hxy, hyy = np.zeros(self.n), np.zeros(self.n), np.zeros(self.n)
        for idx, g in self._groups:
            ev = g.evaluate(px[idx], py[idx])
            phi[idx], gx[idx], gy[idx] = ev.phi, ev.gx, ev.gy
            if ev.hxx is not None:
                hxx[idx], hxy[idx], hyy[idx] = ev.hxx, ev.hxy, ev.hyy
        return PathEval(phi, gx, gy, hxx, hxy, hyy)

    def parameter(self, px, py, x_prev=None) -> np.ndarray:
        """Path parameter x [m]; on closed paths unwrapped to the lap nearest ``x_prev``."""
        if self._single is not None:
            return self._single.parameter(px, py, x_prev)
        out = np.empty(self.n)
        for idx, g in self._groups:
            out[idx] = g.parameter(px[idx], py[idx], None if x_prev is None else x_prev[idx])
        return out

    def point(self, x_m) -> tuple[np.ndarray, np.ndarray]:
        """Position f(x) [m] on each drone's own path at parameter x (N,)."""
        x_m = np.broadcast_to(np.asarray(x_m, float), (self.n,))
        px, py = np.empty(self.n), np.empty(self.n)
        for idx, g in self._groups:
            px[idx], py[idx] = g.point(x_m[idx])
        return px, py

    def tangent(self, x_m) -> tuple[np.ndarray, np.ndarray]:
        """Unit tangent in the direction of travel at parameter x (N,)."""
        x_m = np.broadcast_to(np.asarray(x_m, float), (self.n,))
        tx, ty = np.empty(self.n), np.empty(self.n)
        for idx, g in self._groups:
            tx[idx], ty[idx] = g.tangent(x_m[idx])
        return tx, ty
