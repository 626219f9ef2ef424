"""The 3D scene's camera follows the formation: each viewer's camera is fitted to the drones
when it connects and then carried along with the formation's centre, keeping whatever orbit
and zoom the viewer chose (a "Follow the formation" toggle in the scene's GUI frees it).
New viewers start on the formation (viser's initial camera moves with it), and a ground grid
of 10 m cells (100 m sections) is laid under the drones.

World frame: east, north, up [m], as the scene draws the drones.
"""

from __future__ import annotations

import numpy as np

GRID_CELL_M, GRID_SECTION_M = 10.0, 100.0


def fitted(centre: np.ndarray, span_m: float) -> tuple[tuple, tuple]:
    """(position, look_at) of a camera behind, left of and above ``centre`` that sees a
    formation ``span_m`` across: a 50 deg view at about 1.6 spans away."""
    s = max(span_m, 40.0)
    c = (float(centre[0]), float(centre[1]), 0.0)
    return (c[0] - 0.9 * s, c[1] - 0.9 * s, 0.8 * s), c


def in_view(position, look_at, up, fov_rad: float, aspect: float,
            points: np.ndarray) -> int:
    """How many ``points`` (N, 3) a pinhole camera at ``position`` looking at ``look_at``
    (``up``, vertical field of view ``fov_rad``, width / height ``aspect``) has in its image."""
    p = np.asarray(position, float)
    f = np.asarray(look_at, float) - p
    f /= np.linalg.norm(f) or 1.0
    r = np.cross(f, np.asarray(up, float))
    r /= np.linalg.norm(r) or 1.0
    u = np.cross(r, f)
    d = np.asarray(points, float) - p
    z = d @ f
    half = np.tan(fov_rad / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = (z > 0) & (np.abs(d @ u / z) <= half) & (np.abs(d @ r / z) <= half * aspect)
    return int(np.count_nonzero(ok))


class Follow:
    """Moves every client's camera (and the initial one) with the formation's centre."""

    def __init__(self, server) -> None:
        self.server = server
        self.on = server.gui.add_checkbox("Follow the formation", initial_value=True)
        self.grid = None
        self._centre: dict[int, np.ndarray] = {}  # client id -> the centre it was moved with

    def update(self, points: np.ndarray) -> None:
        if not len(points):
            return
        centre = np.array([float(np.median(points[:, 0])), float(np.median(points[:, 1])), 0.0])
        span = float(np.ptp(points[:, 0]) + np.ptp(points[:, 1]))
        position, look_at = fitted(centre, span)
        cam = self.server.initial_camera
        cam.position, cam.look_at = position, look_at
        self._ground(centre, span)
        clients = self.server.get_clients()
        for gone in set(self._centre) - set(clients):
            del self._centre[gone]
        if not self.on.value:
            self._centre.clear()  # followed again: fitted again
            return
        for cid, client in clients.items():
            before = self._centre.get(cid)
            if before is None:
                client.camera.position, client.camera.look_at = position, look_at
            else:  # carried along, the viewer's own orbit and zoom kept
                shift = centre - before
                client.camera.position = tuple(np.asarray(client.camera.position) + shift)
                client.camera.look_at = tuple(np.asarray(client.camera.look_at) + shift)
            self._centre[cid] = centre

    def _ground(self, centre: np.ndarray, span: float) -> None:
        size = float(np.ceil(max(span, 100.0) * 3 / GRID_SECTION_M) * GRID_SECTION_M)
        snapped = tuple(float(np.round(c / GRID_SECTION_M) * GRID_SECTION_M) for c in centre)
        if self.grid is None or self.grid.width != size:
            if self.grid is not None:
                self.grid.remove()
            self.grid = self.server.scene.add_grid(
                "/ground", width=size, height=size, plane="xy", cell_size=GRID_CELL_M,
                section_size=GRID_SECTION_M, position=snapped, fade_distance=2.0 * size)
        else:
            self.grid.position = snapped

    def in_view(self, points: np.ndarray) -> list[int]:
        """Per client, how many of ``points`` its camera sees (the scene's stats)."""
        out = []
        for client in self.server.get_clients().values():
            c = client.camera
            out.append(in_view(c.position, c.look_at, c.up_direction, c.fov, c.aspect, points))
        return out
