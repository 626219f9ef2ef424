"""Current alerts, derived from the station's state each time they are asked for.

Kinds: ``link_down`` (a stream link that cannot open), ``lost`` (a drone silent past the lost
timeout), ``conflict`` (two vehicles claim one sysid), ``unknown_drone`` (a sysid not in the
config), ``stale_neighbour``, ``outside_omega_b``, ``amplitude_cap`` (from each drone's
FORMATION_STATUS flags), ``refused_frames`` (a link refused frames as unsigned, forged or
replayed in the last ``REFUSED_S``: the link, the source address and the count per cause),
``out_of_formation`` (a drone whose agent is disengaged: not relayed,
so its neighbours neither wait for nor chase it), ``graph_split``: with lost, absent or
disengaged drones removed, the graph falls apart, and the alert names the parts (in a tree one
drone out splits it; each part converges on its own), and ``diverging``: an edge between two
drones in the formation that had been within ``DIVERGING_M`` of each other (in the station's
recent history: the alert is about drifting apart, not the convergence from the start) and
whose gap grew by more than ``DIVERGING_GROWTH_M`` over the last ``DIVERGING_WINDOW_S`` of the
drones' time to above ``DIVERGING_M``.

``alerts(station)`` is the raw condition; what the views show and the session records is the
``AlertBoard``'s: the per-drone flag warnings (``DEBOUNCED``: outside Omega_b, amplitude at
the cap, a stale neighbour) flicker with the oscillation and the path capture, so they are
shown once they have held for ``RAISE_AFTER_S`` and cleared once gone for ``CLEAR_AFTER_S``
(station seconds; "outside Omega_b" was raised 25 times in a 108 s flight). Errors (lost,
conflict, link down, refused frames, diverging, a split graph, ...) carry their own timing
and pass at once. Each shown alert says since when (``since_s``, station clock) and how many
times it has been raised this session (``times``).
"""

from __future__ import annotations

import time

from guidance.graph import components
from wire.messages import Flags
from wire.signing import refused_causes

IMPLAUSIBLE_S = 10.0  # station s an implausible status keeps its alert up
REFUSED_S = 10.0  # station s a refused (unsigned, forged, replayed) frame keeps its alert up
DIVERGING_M = 3.0
DIVERGING_GROWTH_M = 2.0
DIVERGING_WINDOW_S = 5.0
DEBOUNCED = frozenset({"outside_omega_b", "amplitude_cap", "stale_neighbour"})
RAISE_AFTER_S = 2.0  # station s a debounced condition must hold before it is shown
CLEAR_AFTER_S = 3.0  # station s it must be gone before it clears
SEVERITY_ORDER = {"error": 0, "warning": 1, "info": 2}


class AlertBoard:
    """The alerts shown: raw conditions with hysteresis for the ``DEBOUNCED`` kinds."""

    def __init__(self) -> None:
        self._seen: dict[tuple, float] = {}  # key -> station s its condition began (pending)
        self._up: dict[tuple, dict] = {}  # key -> the shown alert
        self._gone: dict[tuple, float] = {}  # key -> station s its condition went away
        self._times: dict[tuple, int] = {}  # key -> raises this session

    def update(self, raw: list[dict], now_s: float) -> tuple[list[dict], list[dict]]:
        """Take this round's raw alerts at station time ``now_s``; returns (raised, cleared)."""
        present = {(a["kind"], a["sysid"]): a for a in raw}
        raised, cleared = [], []
        for key, a in present.items():
            self._gone.pop(key, None)
            if key in self._up:
                self._up[key].update(text=a["text"], severity=a["severity"])
                continue
            first = self._seen.setdefault(key, now_s)
            if a["kind"] not in DEBOUNCED or now_s - first >= RAISE_AFTER_S:
                self._times[key] = self._times.get(key, 0) + 1
                self._up[key] = {**a, "since_s": now_s, "times": self._times[key]}
                raised.append(self._up[key])
        for key in [k for k in self._seen if k not in present]:
            del self._seen[key]
        for key in [k for k in self._up if k not in present]:
            gone = self._gone.setdefault(key, now_s)
            if key[0] not in DEBOUNCED or now_s - gone >= CLEAR_AFTER_S:
                cleared.append(self._up.pop(key))
                del self._gone[key]
        return raised, cleared

    def shown(self) -> list[dict]:
        """Errors first, then warnings, then info; per drone within each."""
        return sorted(self._up.values(), key=lambda a: (SEVERITY_ORDER[a["severity"]],
                                                        a["sysid"] is not None,
                                                        a["sysid"] or 0, a["kind"]))


def diverging(history) -> list[tuple[tuple[int, int], float, float]]:
    """Edges whose gap grew past the thresholds: ((i, j), gap then, gap now); ``history`` is
    the station's deque of (drone time s, {edge: gap m}) rounds."""
    if len(history) < 2:
        return []
    t_now, now = history[-1]
    then = next((g for t, g in history if t >= t_now - DIVERGING_WINDOW_S), None)
    if then is None or history[0][0] > t_now - DIVERGING_WINDOW_S * 0.9:
        return []  # not a whole window of history yet
    grew = [(e, then[e], gap) for e, gap in now.items()
            if e in then and gap > DIVERGING_M and gap - then[e] > DIVERGING_GROWTH_M]
    return [g for g in grew if any(h.get(g[0], DIVERGING_M) < DIVERGING_M for _, h in history)]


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


def _source(addr) -> str:
    return f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) and len(addr) == 2 else str(addr)


def alerts(station) -> list[dict]:
    out: list[dict] = []
    station_now = time.monotonic()

    def add(kind: str, severity: str, text: str, sysid: int | None = None) -> None:
        out.append({"kind": kind, "severity": severity, "sysid": sysid, "text": text})

    for link in station.links + station.forwards:
        if link.last_refused is not None and station_now - link.last_refused[1] < REFUSED_S:
            n = link.stats.refused_signature
            add("refused_frames", "error", f"forged or replayed frames on link {link.name} "
                f"from {_source(link.last_refused[0])}: {n} refused "
                f"({refused_causes(n, link.signing)})")
    for link in station.links:
        if not link.up and link.error:
            add("link_down", "error", f"link {link.name} down: {link.error}")
    vs = station.vehicles
    ids = station.cfg.ids
    down = {i for i in ids if i not in vs or vs[i].lost or vs[i].conflict}
    out_of = {i for i in ids if i in vs and not vs[i].lost and vs[i].status is not None
              and not vs[i].status.flags & Flags.ENGAGED}
    for v in sorted(vs.values(), key=lambda v: v.sysid):
        if v.lost:
            add("lost", "error", f"drone {v.sysid} lost: nothing heard for "
                f"{station.fleet.lost_after_s:g} s", v.sysid)
        if v.conflict:
            add("conflict", "error", f"two vehicles claim sysid {v.sysid} ({v.conflict})",
                v.sysid)
        if not v.in_config:
            add("unknown_drone", "warning", f"sysid {v.sysid} is not in the config", v.sysid)
        if v.implausible is not None and station_now - v.implausible[0] < IMPLAUSIBLE_S:
            add("implausible", "error", f"drone {v.sysid}: {v.refused_status} FORMATION_STATUS "
                f"refused ({v.implausible[1]}): a faulty or spoofed sender; only MAVLink "
                "signing stops a determined spoofer", v.sysid)
        if v.status is None or v.lost:
            continue
        f = v.status.flags
        if v.sysid in out_of:
            add("out_of_formation", "info", f"drone {v.sysid} is out of the formation "
                "(disengaged): not relayed, its neighbours neither wait for nor chase it",
                v.sysid)
        if f & Flags.STALE_NEIGHBOUR:
            add("stale_neighbour", "warning", f"drone {v.sysid}: a neighbour is stale", v.sysid)
        if f & Flags.OUTSIDE_OMEGA_B:
            add("outside_omega_b", "warning", f"drone {v.sysid} is outside Omega_b (far from "
                "its path)", v.sysid)
        if f & Flags.AMPLITUDE_CAPPED:
            add("amplitude_cap", "info", f"drone {v.sysid}: amplitude at its cap", v.sysid)
    for (i, j), then, now in diverging(station.edge_gaps):
        add("diverging", "error", f"formation diverging: gap {i}-{j} grew from {then:.1f} to "
            f"{now:.1f} m in {DIVERGING_WINDOW_S:g} s", i)
    parts = graph_split(ids, station.edges, down | out_of)
    if parts:
        cut = ", ".join(str(p) for p in parts[1:])
        why = sorted(down | out_of)
        add("graph_split", "error", f"graph disconnected by {why}: drones {cut} cut off from "
            f"{parts[0]}")
    return out
