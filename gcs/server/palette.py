"""One colour per drone across every view: the dashboard's plots and fleet table (served as
``/flags.js``'s ``DRONE_COLOURS``) and the 3D scene's drones, trails and legend. Drone ``i``
takes ``DRONE_COLOURS[(i - 1) % 10]`` (matplotlib's tab10, as the reports' figures)."""

from __future__ import annotations

DRONE_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                 "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


def drone_hex(sysid: int) -> str:
    return DRONE_COLOURS[(sysid - 1) % len(DRONE_COLOURS)]


def drone_rgb(sysid: int) -> tuple[int, int, int]:
    h = drone_hex(sysid)
    return int(h[1:3], 16), int(h[3:5], 16), int(h[5:7], 16)
