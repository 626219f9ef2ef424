"""The airborne formation agent: one drone's guidance from its own state and relayed values.

It knows only what a real drone knows: its own position and velocity, and for each neighbour
the last FORMATION_NEIGHBOR the station relayed. Synchronous and socket-free; time is passed
in (``t_s``, the drone's own clock), so tests run it faster than real time.

Neighbour values are extrapolated to now before use (without it, 0.1 s of relay delay at 20 m/s
is a 2 m bias on every gap): the age of a value is the station's hold time, plus its time from
the station to here in this drone's clock (the station stamps its reckoning of that clock,
``sent_time_us``; from a station that does not, its estimate ``transit_ms``: see
``NeighborState.age_at_arrival_s``), plus the time since it arrived, and x_bar advances at
its relayed rate (the rearmost estimate at no less than v,
``guidance.consensus.advance_estimate``). Clocks of different drones are never compared here:
a neighbour's ``measured_time_boot_ms`` only orders its own values (older ones within
``REORDER_WINDOW_MS`` are dropped; a jump further back means it rebooted, and is accepted). A
neighbour silent for ``stale_after_s`` is stale: left out of the consensus and flagged; with
every neighbour stale the amplitude is held. The ``meeting`` law's plan (``guidance.meeting``)
is relayed the same way: each neighbour's copy is advanced by its age (front and rear at their
rate, the time to meet counted down), and an entry it took from this drone is ignored (split
horizon, per entry). That law plans on the drone's speed curve (``curves``: the achieved average
speed at each model speed asked), which only the simulator measures; an agent without one
refuses the law, at construction and on a PARAM_SET. An assignment is validated, then applied whole
(new path, neighbour set and guidance state) or not at all. Gains are parameters
(``wire.params``): a set is validated as a config would be, then the guidance is
retuned in flight (A, the window and the law's state carry over), or nothing changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidance.consensus import NeighbourValues, advance_estimate, needs_curve
from guidance.formation import FormationGuidance, Gains
from guidance.graph import EdgeLayout
from guidance.meeting import COLUMNS
from guidance.pathset import PathSet, PathSpec
from wire import params
from wire.messages import Assignment, AssignmentAck, Flags, FormationStatus, NeighborState

DEFAULT_STALE_AFTER_S = 1.5
REORDER_WINDOW_MS = 2000  # an older measurement within this is reordering, beyond it a reboot


@dataclass
class _Heard:
    state: NeighborState
    received_s: float  # own clock
    age_s: float  # the value's age as it arrived [s, own clock]


class FormationAgent:
    """Guidance of drone ``sysid`` (N = 1) fed by relayed neighbour states."""

    def __init__(self, sysid: int, gains: Gains, path: PathSpec, neighbours: tuple[int, ...],
                 revision: int = 0, stale_after_s: float = DEFAULT_STALE_AFTER_S,
                 dt_hint_s: float | None = None,
                 curves: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """``curves``: the drone's speed curve, (model speeds, achieved speeds) [m/s] (K,)
        each, for the ``meeting`` law (``guidance.meeting.MeetingConsensus.set_curves``)."""
        self.sysid, self.gains, self.stale_after_s = sysid, gains, stale_after_s
        self._dt_hint = dt_hint_s
        self.curves = curves
        self._check_curve(gains)
        self.heard: dict[int, _Heard] = {}
        self._install(path, tuple(neighbours), revision)
        self.engaged = True
        self.stale: tuple[int, ...] = ()

    def _install(self, path: PathSpec, neighbours: tuple[int, ...], revision: int) -> None:
        guidance = FormationGuidance(PathSet([path]), EdgeLayout.single(len(neighbours)),
                                     self.gains, self._dt_hint)
        self._give_curve(guidance)
        # built completely before anything is swapped in: never half a formation
        self.path, self.neighbours, self.revision, self.guidance = (path, neighbours, revision,
                                                                    guidance)
        self.heard = {k: v for k, v in self.heard.items() if k in neighbours}

    # -- from the station --------------------------------------------------------------------
    def on_neighbour(self, ns: NeighborState, now_s: float) -> bool:
        """Store a relayed value; False if it is not for us, not a neighbour, or older."""
        if ns.target_system != self.sysid or ns.neighbor_sysid not in self.neighbours:
            return False
        old = self.heard.get(ns.neighbor_sysid)
        if old is not None:
            back_ms = old.state.measured_time_boot_ms - ns.measured_time_boot_ms
            if 0 < back_ms <= REORDER_WINDOW_MS:
                return False  # reordered on the way: keep the newer one
            # a jump further back than any reordering is the neighbour rebooting: accept
        self.heard[ns.neighbor_sysid] = _Heard(ns, now_s, ns.age_at_arrival_s(now_s))
        return True

    def on_assignment(self, a: Assignment, station_sysid: int) -> AssignmentAck:
        """Apply a new path and neighbour set atomically, or refuse it whole."""
        if a.revision < self.revision:
            return AssignmentAck(station_sysid, a.revision, "old_revision")
        try:
            PathSet([a.path]).evaluate(np.zeros(1), np.zeros(1))
        except (ValueError, ZeroDivisionError, FloatingPointError):
            return AssignmentAck(station_sysid, a.revision, "invalid")
        if a.revision > self.revision or a.path != self.path or a.neighbours != self.neighbours:
            self._install(a.path, a.neighbours, a.revision)
        return AssignmentAck(station_sysid, a.revision, "accepted")

    # -- parameters (PARAM_* protocol) -------------------------------------------------------
    def param_values(self) -> list[tuple[str, float]]:
        return params.values(self.gains, self.stale_after_s)

    def set_param(self, name: str, value: float) -> str | None:
        """Apply one parameter whole, or refuse it: returns None or the reason."""
        try:
            if name == params.STALE:
                self.stale_after_s = params.check_stale(value)
                return None
            gains = params.apply(self.gains, name, value)
            self._check_curve(gains)
            guidance = self.guidance.retuned(gains, self._dt_hint)
            self._give_curve(guidance)
        except ValueError as exc:
            return str(exc)
        self.gains, self.guidance = gains, guidance
        return None

    def _give_curve(self, guidance: FormationGuidance) -> None:
        """The drone's speed curve to a meeting law that has none yet (new, or switched to;
        a retuned one carries its own)."""
        law = guidance.law
        if law.name == "meeting" and law.curves is None:
            law.set_curves(*(np.asarray(c, float)[:, None] for c in self.curves))

    def _check_curve(self, gains: Gains) -> None:
        refused = needs_curve(gains.consensus_law) if self.curves is None else None
        if refused:
            raise ValueError(f"drone {self.sysid}: {refused}")

    # -- each control tick -------------------------------------------------------------------
    def _neighbour_values(self, now_s: float):
        k = len(self.neighbours)
        x_bar, x_rate, dt = np.zeros(k), np.zeros(k), np.zeros(k)
        fresh, echo = np.zeros(k, bool), np.zeros(k, bool)
        rear, rate, age = np.full(k, np.inf), np.zeros(k), np.zeros(k)
        plan, plan_echo = np.full((k, COLUMNS), np.nan), np.zeros((k, COLUMNS), bool)
        for j, sysid in enumerate(self.neighbours):
            h = self.heard.get(sysid)
            if h is None:
                continue  # never heard: not fresh, no estimate (inf)
            s = h.state
            dt[j] = h.age_s + (now_s - h.received_s)
            fresh[j] = now_s - h.received_s < self.stale_after_s
            x_bar[j], x_rate[j] = s.x_bar_m, s.x_bar_dot_mps
            rear[j], rate[j], age[j] = s.rear_m, s.rear_rate_mps, s.rear_age_s
            echo[j] = s.rear_via == self.sysid
            if s.plan:
                plan[j], plan_echo[j] = s.plan, np.equal(s.plan_via, self.sysid)
        rear[~np.isfinite(rear)] = np.inf  # a neighbour without an estimate offers none
        rear, age = advance_estimate(rear, rate, age, dt, self.gains.advance_floor)
        x_bar = x_bar + x_rate * dt
        self.stale = tuple(n for n, f in zip(self.neighbours, fresh, strict=True) if not f)
        return (NeighbourValues(x_bar, fresh, rear, rate, age, echo, plan, plan_echo, dt),
                bool(fresh.any()))

    def step(self, t_s: float, dt_s: float, px: float, py: float, vx: float,
             vy: float) -> float:
        """Heading-rate command [rad/s] at the drone's time ``t_s`` [s]."""
        g = self.guidance
        g.observe(t_s, np.array([px]), np.array([py]))
        nb, any_fresh = self._neighbour_values(t_s)
        hold = bool(self.neighbours) and not any_fresh
        if not self.engaged:  # disengaged: follow the path, A decays smoothly to 0
            g.x_bar_dot_d = np.full(1, self.gains.v)
            hold = True
        omega = g.control(t_s, dt_s, np.array([vx]), np.array([vy]), nb, hold=hold)
        return float(omega[0])

    def status(self, time_boot_ms: int) -> FormationStatus:
        """FORMATION_STATUS of the last tick."""
        g = self.guidance
        flags = Flags.ENGAGED if self.engaged else 0
        if g.average.full:
            flags |= Flags.WINDOW_FULL
        if self.stale:
            flags |= Flags.STALE_NEIGHBOUR
        if self.neighbours and len(self.stale) == len(self.neighbours):
            flags |= Flags.ALL_STALE
        if bool(g.capped[0]):
            flags |= Flags.AMPLITUDE_CAPPED
        if not bool(g.inside[0]):
            flags |= Flags.OUTSIDE_OMEGA_B
        law = g.law
        # a disengaged drone is out of the consensus: it offers no rearmost estimate (a frozen
        # one would hold its neighbours back), and the station stops relaying it
        rear = float(getattr(law, "rear", [np.nan])[0]) if self.engaged else float("nan")
        return FormationStatus(
            time_boot_ms, self.revision, float(g.x[0]), float(g.x_bar[0]),
            float(g.x_bar_dot[0]), float(g.phi[0]), float(g.gamma[0]), float(g.amplitude[0]),
            float(g.e[0]), float(g.x_bar_dot_d[0]),
            rear if np.isfinite(rear) else float("nan"),
            float(getattr(law, "rear_rate", [0.0])[0]), float(getattr(law, "rear_age", [0.0])[0]),
            self._via_sysid(), law.name, flags, *self._plan())

    def _sysid(self, via: int) -> int:
        return 0 if via < 0 else self.neighbours[via]

    def _via_sysid(self) -> int:
        if self.guidance.law.name == "meeting":
            return 0
        return self._sysid(int(getattr(self.guidance.law, "via", [-1])[0]))

    def _plan(self) -> tuple[tuple[float, ...], tuple[int, ...]]:
        """The meeting law's estimates and the sysid each came from; () otherwise, and
        while disengaged (out of the consensus, as the rearmost estimate) or before the
        first tick."""
        law = self.guidance.law
        if law.name != "meeting" or not self.engaged or not np.isfinite(law.est[0]).all():
            return (), ()
        return (tuple(float(v) for v in law.est[0]),
                tuple(self._sysid(int(v)) for v in law.via[0]))
