"""Current alerts, derived from the station's state each time they are asked for.

Kinds: ``link_down`` (a stream link that cannot open), ``lost`` (a drone silent past the lost
timeout), ``conflict`` (two vehicles claim one sysid), ``unknown_drone`` (a sysid not in the
config), ``stale_neighbour``, ``outside_omega_b``, ``amplitude_cap`` (from each drone's
FORMATION_STATUS flags) and ``graph_split``: with lost or absent drones removed, the graph falls
apart, and the alert names which drones are cut off from which (in a tree one lost drone
splits it).
"""

from __future__ import annotations

from gcs.protocol.messages import Flags
from guidance.graph import components


def graph_split(ids: list[int], edges: list[tuple[int, int]], down: set[int]) -> list[list[int]]:
    """Connected groups of the drones still up (largest first), if there is more than one."""
    up = [i for i in ids if i not in down]
    index = {i: k for k, i in enumerate(up)}
    kept = [(index[a], index[b]) for a, b in edges if a in index and b in index]
    if len(up) < 2:
        return []
    labels = components(len(up), kept).tolist()
    groups: dict[int, list[int]] = {}
    for i, lab in zip(up, labels, strict=True):
        groups.setdefault(lab, []).append(i)
    parts = sorted(groups.values(), key=lambda g: (-len(g), g))
    return parts if len(parts) > 1 else []


def alerts(station) -> list[dict]:
    out: list[dict] = []

    def add(kind: str, severity: str, text: str, sysid: int | None = None) -> None:
        out.append({"kind": kind, "severity": severity, "sysid": sysid, "text": text})

    for link in station.links:
        if not link.up and link.error:
            add("link_down", "error", f"link {link.name} down: {link.error}")
    vs = station.vehicles
    ids = station.cfg.ids
    down = {i for i in ids if i not in vs or vs[i].lost or vs[i].conflict}
    for v in sorted(vs.values(), key=lambda v: v.sysid):
        if v.lost:
            add("lost", "error", f"drone {v.sysid} lost: nothing heard for "
                f"{station.fleet.lost_after_s:g} s", v.sysid)
        if v.conflict:
            add("conflict", "error", f"two vehicles claim sysid {v.sysid} ({v.conflict})",
                v.sysid)
        if not v.in_config:
            add("unknown_drone", "warning", f"sysid {v.sysid} is not in the config", v.sysid)
        if v.status is None or v.lost:
            continue
        f = v.status.flags
        if f & Flags.STALE_NEIGHBOUR:
            add("stale_neighbour", "warning", f"drone {v.sysid}: a neighbour is stale", v.sysid)
        if f & Flags.OUTSIDE_OMEGA_B:
            add("outside_omega_b", "warning", f"drone {v.sysid} is outside Omega_b (far from "
                "its path)", v.sysid)
        if f & Flags.AMPLITUDE_CAPPED:
            add("amplitude_cap", "info", f"drone {v.sysid}: amplitude at its cap", v.sysid)
    parts = graph_split(ids, station.edges, down)
    if parts:
        cut = ", ".join(str(p) for p in parts[1:])
        why = sorted(down)
        add("graph_split", "error", f"graph disconnected by {why}: drones {cut} cut off from "
            f"{parts[0]}")
    return out
