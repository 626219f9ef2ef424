"""Changing the formation in flight: validate -> diff -> apply, whole or rolled back.

A new config (uploaded, or the running one with new edges or gains) is first validated exactly
as a file is (``formation.config``), then compared with the running one (``diff``). Applying it:

1. refused outright if the home moves (every path is in metres from it), if a drone it names
   is not connected (unless forced: that drone is *pending* and gets its assignment when it
   appears), or if no order of single parameter sets keeps every intermediate gain set valid;
2. revision r = running + 1: every connected drone gets its FORMATION_ASSIGNMENT (path and
   neighbour set) and then its changed FORM_* parameters, each acknowledged;
3. all acknowledged: the station switches to the new config (relay edges, monitor);
   anything refused or timed out: **rollback**, the previous config re-sent as revision r + 1
   (drones refuse older revisions, so the old content travels under a newer number) and the
   old parameter values restored; the station stays on the old config.

Each drone's outcome is reported (acked / refused / timed_out / not_connected / pending), and
the whole apply is recorded as an event with who asked.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

from formation.config import FormationConfig
from gcs.core.requests import Result
from guidance.formation import Gains
from wire import params
from wire.messages import Assignment


class ApplyRefusedError(ValueError):
    """The config cannot be applied as asked (nothing was sent)."""


@dataclass
class Diff:
    added: list[int] = field(default_factory=list)
    removed: list[int] = field(default_factory=list)
    paths: dict[int, tuple[dict, dict]] = field(default_factory=dict)
    edges_added: list[tuple[int, int]] = field(default_factory=list)
    edges_removed: list[tuple[int, int]] = field(default_factory=list)
    gains: dict[str, tuple[float, float]] = field(default_factory=dict)
    home_moved: bool = False
    other: list[str] = field(default_factory=list)  # sections that do not travel to drones

    @property
    def empty(self) -> bool:
        return not (self.added or self.removed or self.paths or self.edges_added
                    or self.edges_removed or self.gains or self.home_moved)

    def as_dict(self) -> dict:
        return {"added": self.added, "removed": self.removed,
                "paths": {str(k): {"old": o, "new": n} for k, (o, n) in self.paths.items()},
                "edges_added": [list(e) for e in self.edges_added],
                "edges_removed": [list(e) for e in self.edges_removed],
                "gains": {k: {"old": o, "new": n} for k, (o, n) in self.gains.items()},
                "home_moved": self.home_moved, "other": self.other, "empty": self.empty}


def _edges(cfg: FormationConfig) -> set[tuple[int, int]]:
    return {(min(a, b), max(a, b)) for a, b in cfg.graph.edges}


def diff(old: FormationConfig, new: FormationConfig) -> Diff:
    d = Diff()
    before = {x.id: x for x in old.drones}
    after = {x.id: x for x in new.drones}
    d.added = sorted(set(after) - set(before))
    d.removed = sorted(set(before) - set(after))
    for i in sorted(set(before) & set(after)):
        if before[i].path != after[i].path:
            d.paths[i] = (before[i].path.model_dump(), after[i].path.model_dump())
    d.edges_added = sorted(_edges(new) - _edges(old))
    d.edges_removed = sorted(_edges(old) - _edges(new))
    g0 = dict(params.values(old.gains.gains(), 0.0))
    g1 = dict(params.values(new.gains.gains(), 0.0))
    d.gains = {k: (g0[k], g1[k]) for k in params.TABLE if g0[k] != g1[k]}
    d.home_moved = old.home != new.home
    d.other = [name for name in ("name", "description", "sim", "station")
               if getattr(old, name) != getattr(new, name)]
    return d


def param_order(old: Gains, new: Gains) -> list[tuple[str, float]]:
    """Changed parameters in an order whose every intermediate gain set is valid (a drone
    validates each set alone); ``ApplyRefusedError`` if there is none."""
    target = dict(params.values(new, 0.0))
    todo = {k: target[k] for k, v in params.values(old, 0.0) if k in params.TABLE
            and v != target[k]}
    order, g = [], old
    while todo:
        for name, value in todo.items():
            try:
                g = params.apply(g, name, value)
            except ValueError:
                continue
            order.append((name, value))
            del todo[name]
            break
        else:
            raise ApplyRefusedError("no order of parameter sets keeps the gains valid on the way: "
                               + ", ".join(sorted(todo)))
    return order


def neighbours_of(cfg: FormationConfig, sysid: int) -> tuple[int, ...]:
    return tuple(sorted({b for a, b in cfg.graph.edges if a == sysid}
                        | {a for a, b in cfg.graph.edges if b == sysid}))


class FormationManager:
    """The running config and revision; applies new ones (one at a time)."""

    def __init__(self, station, revision: int = 0) -> None:
        self.station = station
        self.revision = revision
        self.pending: dict[int, str] = {}  # sysid -> why it waits (forced apply)
        self._lock = asyncio.Lock()

    @property
    def config(self) -> FormationConfig:
        return self.station.cfg

    def _connected(self, sysid: int) -> bool:
        v = self.station.vehicles.get(sysid)
        return v is not None and not v.lost and bool(v.routes)

    async def _push(self, cfg: FormationConfig, revision: int, sets, sysids) -> dict[int, Result]:
        req = self.station.requests

        async def one(sysid: int) -> Result:
            try:
                path = next(d for d in cfg.drones if d.id == sysid).path.spec()
                r = await req.push_assignment(Assignment(sysid, revision, path,
                                                         neighbours_of(cfg, sysid)))
                for name, value in sets if r.ok else ():
                    r = await req.set_param(sysid, name, value)
                    if not r.ok:
                        break
            except Exception as exc:  # e.g. a value the wire cannot carry: this drone failed
                return Result(sysid, f"revision {revision}", "failed",
                              f"{type(exc).__name__}: {exc}")
            return r

        results = await asyncio.gather(*(one(i) for i in sysids))
        return dict(zip(sysids, results, strict=True))

    async def apply(self, new: FormationConfig, who: str, force: bool = False,
                    base_revision: int | None = None) -> dict:
        """Apply ``new``; with ``base_revision`` (the revision the edit was made on), only if
        that is still the running one (compare-and-set: an edit of an older revision would
        silently undo what was applied since)."""
        async with self._lock:
            if base_revision is not None and base_revision != self.revision:
                raise ApplyRefusedError(
                    f"this edit was made on revision {base_revision}, but revision "
                    f"{self.revision} is running now: reload it and edit again")
            old = self.config
            d = diff(old, new)
            if d.home_moved:
                raise ApplyRefusedError("home: cannot move in flight (every path is relative "
                                        "to it)")
            missing = [i for i in new.ids if not self._connected(i)]
            if missing and not force:
                raise ApplyRefusedError(f"drones {missing} are not connected: apply with force to "
                                   "leave them pending")
            sets = param_order(old.gains.gains(), new.gains.gains())
            rev = self.revision + 1
            live = [i for i in new.ids if i not in missing]
            results = await self._push(new, rev, sets, live)
            drones = {i: {"state": r.state, "reason": r.reason} for i, r in results.items()}
            for i in missing:
                drones[i] = {"state": "pending", "reason": "not connected"}
            switched = all(r.ok for r in results.values())
            if switched:
                try:
                    self.station.reconfigure(new)
                except Exception as exc:  # the station could not follow: all go back
                    switched = False
                    self.station.reconfigure(old)
                    for v in drones.values():
                        v["reason"] = f"station: {type(exc).__name__}: {exc}"
            if switched:
                self.revision = rev
                self.pending = dict.fromkeys(missing, "not connected")
                outcome = "applied"
            else:
                back = param_order(new.gains.gains(), old.gains.gains())
                undo_rev = rev + 1
                undo = await self._push(old, undo_rev, [(n, v) for n, v in back],
                                        [i for i in old.ids if self._connected(i)])
                self.revision = undo_rev
                for i, r in undo.items():
                    if i in drones:
                        drones[i]["rollback"] = r.state
                outcome = "rolled_back"
            self.station.fleet.event("formation", 0, f"{who}: revision {rev} {outcome} "
                                      f"({len(live)} drones, {len(missing)} pending)")
            if self.station.recorder is not None:
                self.station.recorder.record_revision(
                    self.revision, who, outcome, new if outcome == "applied" else old)
            return {"outcome": outcome, "revision": self.revision, "diff": d.as_dict(),
                    "drones": {str(k): v for k, v in sorted(drones.items())}}

    async def serve_pending(self) -> None:
        """Push the running assignment to pending drones that have appeared. Only the
        assignment: their gains are those they were launched with (README limitation)."""
        for sysid in [i for i in self.pending if self._connected(i)]:
            res = await self._push(self.config, self.revision, [], [sysid])
            if res[sysid].ok:
                del self.pending[sysid]
                self.station.fleet.event("formation", sysid, f"drone {sysid}: pending "
                                          f"assignment r{self.revision} acked")
