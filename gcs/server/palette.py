"""One colour per drone across every view: the dashboard's plots and fleet table (served as
``/flags.js``'s ``DRONE_COLOURS``) and the 3D scene's drones, trails and legend. Drone ``i``
takes ``DRONE_COLOURS[(i - 1) % 10]`` (matplotlib's tab10, as the reports' figures).

A graph edge's colour says its gap |x_bar_i - x_bar_j|: green below 1 m, amber below 5 m, red
beyond, grey unknown (the 3D scene and the map; web/graph.js keeps the same thresholds)."""

from __future__ import annotations

DRONE_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                 "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


def drone_hex(sysid: int) -> str:
    return DRONE_COLOURS[(sysid - 1) % len(DRONE_COLOURS)]


def drone_rgb(sysid: int) -> tuple[int, int, int]:
    h = drone_hex(sysid)
    return int(h[1:3], 16), int(h[3:5], 16), int(h[5:7], 16)


def error_colour(err: float | None) -> tuple[int, int, int]:
    """An edge's colour for its gap [m] (module docstring)."""
    if err is None or err != err:  # unknown, or NaN
        return (150, 150, 150)
    a = abs(err)
    return (44, 160, 44) if a < 1 else (230, 161, 0) if a < 5 else (214, 39, 40)


def error_hex(err: float | None) -> str:
    r, g, b = error_colour(err)
    return f"#{r:02x}{g:02x}{b:02x}"
