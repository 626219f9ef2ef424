"""The dashboard's 2D map: what it draws, as GeoJSON in WGS84 (``GET /api/map``).

The station works on the local ENU plane of the config's ``home`` (east_m, north_m); the map
is a web map (MapLibre GL JS, vendored), so every geometry is converted with pymap3d here and
the page draws what it is given:

- ``paths``: each drone's path (a line drawn ``LINE_HALF_M`` either side of its origin, an
  ellipse as a closed polyline), and ``envelopes``: the path offset by +-A at its drone's
  current amplitude (ellipses: semi-axes +-A, as in the 3D scene);
- ``drones``: the ground monitor's last fix of each drone, with its course (degrees clockwise
  from north, as a map rotates icons), colour (``gcs.server.palette``) and whether it is lost;
- ``edges``: the communication graph between drones that have a position, with the monitor's
  |x_bar_i - x_bar_j| and the graph card's colour for it;
- ``grid``: a metric grid on the ENU plane (every ``grid_m``, 100 m or 500 m), around the paths'
  origins and the drones, drawn when there is no basemap; ``home`` and ``bounds``
  ([[west, south], [east, north]] of the drones, or of the paths before any fix) for fitting.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from gcs.core.geometry import path_points
from gcs.server.palette import drone_hex, error_hex
from guidance.pathset import LineSpec

GRID_CELLS_MAX = 40  # per axis: a coarser step beyond this


class Geo:
    """ENU metres <-> [lon_deg, lat_deg] about one home."""

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        self.home = (lat_deg, lon_deg, alt_m)

    def lonlat(self, east_m, north_m) -> np.ndarray:
        """(n, 2) [lon_deg, lat_deg] of ENU points on the home's plane."""
        e, n = np.atleast_1d(np.asarray(east_m, float)), np.atleast_1d(np.asarray(north_m, float))
        lat, lon, _ = pymap3d.enu2geodetic(e, n, np.zeros_like(e), *self.home)
        return np.stack([np.asarray(lon, float), np.asarray(lat, float)], axis=1)

    def line(self, pts: np.ndarray) -> list[list[float]]:
        return np.round(self.lonlat(pts[:, 0], pts[:, 1]), 7).tolist()


def _feature(geometry_type: str, coords, **props) -> dict:
    return {"type": "Feature", "properties": props,
            "geometry": {"type": geometry_type, "coordinates": coords}}


def _collection(features: list) -> dict:
    return {"type": "FeatureCollection", "features": features}


def _grid(geo: Geo, points: np.ndarray) -> tuple[dict, float]:
    """Grid lines every 100 m (500 m, 1 km... when wide) covering ``points`` (ENU) + margin."""
    lo, hi = points.min(axis=0) - 300.0, points.max(axis=0) + 300.0
    step = 100.0
    while max(hi - lo) / step > GRID_CELLS_MAX:
        step *= 5.0 if str(int(step)).startswith("1") else 2.0
    lo, hi = np.floor(lo / step) * step, np.ceil(hi / step) * step
    lines = []
    for e in np.arange(lo[0], hi[0] + step / 2, step):
        lines.append(_feature("LineString", geo.line(np.array([[e, lo[1]], [e, hi[1]]])),
                              east_m=float(e)))
    for n in np.arange(lo[1], hi[1] + step / 2, step):
        lines.append(_feature("LineString", geo.line(np.array([[lo[0], n], [hi[0], n]])),
                              north_m=float(n)))
    return _collection(lines), step


def map_state(station, basemap: bool = False) -> dict:
    """Everything the map card draws, from the station's config, monitor and fleet."""
    cfg, mon = station.cfg, station.monitor
    geo = Geo(cfg.home.lat_deg, cfg.home.lon_deg, cfg.home.alt_m)
    amp = {v.sysid: v.status.amplitude_m for v in station.vehicles.values()
           if v.status is not None}
    lost = {v.sysid for v in station.vehicles.values() if v.lost}
    paths, envelopes, anchors = [], [], []
    for d in cfg.drones:
        spec = d.path.spec()
        paths.append(_feature("LineString", geo.line(path_points(spec)), sysid=d.id,
                              colour=drone_hex(d.id)))
        anchors.append((spec.origin_x_m, spec.origin_y_m) if isinstance(spec, LineSpec)
                       else (spec.center_x_m, spec.center_y_m))
        a = float(amp.get(d.id, 0.0) or 0.0)
        if a > 0.05:
            for side in (+a, -a):
                envelopes.append(_feature("LineString", geo.line(path_points(spec, side)),
                                          sysid=d.id, amplitude_m=round(a, 2)))
    tracks = {i: t for i, t in mon.tracks.items() if t.wall_s}
    where = {i: (t.east_m, t.north_m) for i, t in tracks.items()}
    drones = []
    for i, t in sorted(tracks.items()):
        lon, lat = geo.lonlat(t.east_m, t.north_m)[0]
        drones.append(_feature("Point", [round(float(lon), 7), round(float(lat), 7)], sysid=i,
                               course_deg=round((90.0 - math.degrees(t.course_rad)) % 360, 1),
                               colour=drone_hex(i), lost=i in lost, east_m=round(t.east_m, 2),
                               north_m=round(t.north_m, 2)))
    edges = []
    for a, b in station.edges:
        if a in where and b in where:
            err = mon.edge_error_m.get((a, b))
            edges.append(_feature("LineString",
                                  geo.line(np.array([where[a], where[b]])), a=a, b=b,
                                  error_m=None if err is None else round(float(err), 2),
                                  colour=error_hex(err)))
    pts = np.array(list(where.values()) or anchors, float)
    corners = geo.lonlat(pts[:, 0], pts[:, 1])
    grid, step = _grid(geo, np.concatenate([pts, np.array(anchors, float)]))
    return {"home": [cfg.home.lon_deg, cfg.home.lat_deg],
            "bounds": [corners.min(axis=0).round(7).tolist(),
                       corners.max(axis=0).round(7).tolist()],
            "paths": _collection(paths), "envelopes": _collection(envelopes),
            "drones": _collection(drones), "edges": _collection(edges),
            "grid": None if basemap else grid, "grid_m": step, "basemap": basemap}


PMTILES_RASTER = {2: "png", 3: "jpeg", 4: "webp", 5: "avif"}  # PMTiles v3 header byte 99


def check_basemap(path) -> str:
    """The raster tile type of a PMTiles v3 basemap file, or ValueError saying what is wrong
    (vector tiles would need a style and glyphs the station does not ship)."""
    from pathlib import Path

    p = Path(path)
    try:
        with p.open("rb") as f:
            head = f.read(127)
    except OSError as e:
        raise ValueError(f"basemap {p}: cannot be read ({e.strerror or e})") from None
    if len(head) < 127 or head[:7] != b"PMTiles":
        raise ValueError(f"basemap {p}: not a PMTiles file (no 'PMTiles' header)")
    if head[7] != 3:
        raise ValueError(f"basemap {p}: PMTiles version {head[7]}; version 3 is read "
                         "(convert with `pmtiles convert`)")
    kind = PMTILES_RASTER.get(head[99])
    if kind is None:
        raise ValueError(f"basemap {p}: tile type {head[99]} is not raster; the map draws "
                         "raster tiles (png, jpeg, webp, avif) only")
    return kind
