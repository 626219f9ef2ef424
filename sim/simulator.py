"""Batch simulation of a formation: N unicycles under the same guidance an agent runs.

The simulator is headless and deterministic from ``sim.seed``: initial poses, airspeed offsets
and gusts all draw from one ``numpy.random.Generator``. Neighbour exchange is ideal: each drone
reads its neighbours' x_bar of the same tick (a zero-delay relay) and their law state of the
previous tick, advanced by one step. Time is a step counter times dt, never a clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation.config import FormationConfig
from guidance.consensus import NeighbourValues, advance_estimate
from guidance.formation import FormationGuidance
from guidance.graph import EdgeLayout
from guidance.kernels import Kernels
from guidance.pathset import PathSet, PathSpec
from sim import compiled
from sim.calibration import speed_curves
from sim.dynamics import Unicycles, Wind, unicycle_step

LOG_FIELDS = ("x_m", "y_m", "heading_rad", "x", "x_bar", "phi", "gamma", "amplitude", "e",
              "x_bar_dot_d", "omega")  # the CSV's columns after t_s, drone
EXTRA_FIELDS = ("x_bar_dot",)  # logged for figures, not in the CSV
CONVERGED_GAP_M = 1.0
CURVES_KEPT = 8  # single configs' speed curves kept by Simulation.calibrate
_CURVES: dict[tuple[str, int, str], tuple[np.ndarray, np.ndarray]] = {}


@dataclass
class Result:
    """Logged trajectories (``logs[name]`` is (steps, N)) and per-step metrics."""

    ids: list[int]
    edges: np.ndarray  # (E, 2) drone indices
    dt_s: float
    t_s: np.ndarray  # logged times
    logs: dict[str, np.ndarray]
    max_gap_m: np.ndarray  # at every logged step and the last: max over edges |x_bar_i - x_bar_j|
    gap_t_s: np.ndarray  # the times of max_gap_m
    max_abs_omega: float
    saturated_drone_s: float
    any_saturated_s: float
    final_gaps_m: np.ndarray
    capped_drone_s: float = 0.0  # drone-seconds at the amplitude cap, over the run's drones
    summary: dict = field(default_factory=dict)

    def converged_at(self, gap_m: float = CONVERGED_GAP_M) -> float | None:
        """First time after which the largest neighbour gap stays below ``gap_m`` [s], resolved
        to the log interval (gaps are taken at the logged steps and the last one, so the
        summary can be recomputed from the CSV); None if it is not below at the end."""
        above = np.flatnonzero(~(self.max_gap_m < gap_m))  # NaN counts as above
        if above.size == 0:
            return float(self.gap_t_s[0])
        if above[-1] == self.max_gap_m.size - 1:
            return None
        return float(self.gap_t_s[above[-1] + 1])


def initial_poses(cfg: FormationConfig, paths: PathSet, rng: np.random.Generator,
                  configured: bool = True):
    """Drawn in each path's frame from ``sim.initial`` (the paper's recipe), then replaced by
    the drones' own ``initial`` poses where given (``configured``)."""
    n = paths.n
    spread = cfg.sim.initial
    along = rng.uniform(*spread.along_m, n)
    left = rng.uniform(*spread.left_m, n)
    rel = rng.uniform(*spread.heading_rad, n)
    bx, by = paths.point(along)
    tx, ty = paths.tangent(along)
    px, py = bx - left * ty, by + left * tx
    theta = np.arctan2(ty, tx) + rel
    for k, d in enumerate(cfg.drones if configured else []):
        if d.initial is not None:
            px[k], py[k], theta[k] = d.initial.x_m, d.initial.y_m, d.initial.heading_rad
    return px, py, theta


@dataclass
class RunSetup:
    """One formation of a simulation: its config, seed, paths, edges (its own drone indices),
    airspeed offsets [m/s] and ids. A batch flies several side by side (``sim.batch``)."""

    cfg: FormationConfig
    seed: int
    specs: list[PathSpec]
    edges: list[tuple[int, int]]
    offsets: np.ndarray
    ids: list[int]
    configured: bool = True

    @classmethod
    def of(cls, cfg: FormationConfig, seed: int | None = None) -> RunSetup:
        return cls(cfg, cfg.sim.seed if seed is None else seed,
                   [d.path.spec() for d in cfg.drones], cfg.edge_indices(),
                   np.array([d.airspeed_offset_mps for d in cfg.drones]), cfg.ids)

    def draw(self, paths: PathSet):
        """The run's seeded initial state, drawn in a fixed order from its own generator:
        poses, offsets, then the wind's first gusts (its rng keeps drawing the gusts)."""
        sim, n = self.cfg.sim, paths.n
        rng = np.random.default_rng(self.seed)
        px, py, theta = initial_poses(self.cfg, paths, rng, self.configured)
        offsets = self.offsets
        if sim.airspeed_offset_std_mps:
            offsets = offsets + rng.normal(0.0, sim.airspeed_offset_std_mps, n)
        w = sim.wind
        wind = Wind(n, w.east_mps, w.north_mps, w.gust_std_mps, w.gust_tau_s, rng,
                    w.gust_per_drone)
        return px, py, theta, offsets, wind


class Simulation:
    """A formation config made runnable: paths, graph, guidance and plant.

    It may hold several disjoint formations (``runs``), flown in the same arrays with
    per-drone gains: ``sim.batch`` builds those for sweeps; the maths is the same call.

    ``kernels``: how the per-tick arithmetic runs; None takes ``sim.compiled.kernels()``
    (the guidance's functions compiled by numba where it is installed), ``NUMPY`` the
    reference (``guidance.kernels``). The plant's step follows the same choice."""

    def __init__(self, cfg: FormationConfig, seed: int | None = None,
                 kernels: Kernels | None = None) -> None:
        self._setup([RunSetup.of(cfg, seed)], kernels=kernels)

    @classmethod
    def fleet(cls, template: FormationConfig, specs: list[PathSpec],
              edges: list[tuple[int, int]], seed: int | None = None,
              kernels: Kernels | None = None) -> Simulation:
        """A synthetic fleet of any size (beyond the 250 sysids a config can name) that takes
        gains and sim settings from ``template``; drones are indexed 0..N-1. For benchmarks."""
        sim = cls.__new__(cls)
        seed = template.sim.seed if seed is None else seed
        sim._setup([RunSetup(template, seed, specs, edges, np.zeros(len(specs)),
                             list(range(len(specs))), configured=False)], kernels=kernels)
        return sim

    def _setup(self, runs: list[RunSetup], gains=None, wind_of=None,
               kernels: Kernels | None = None) -> None:
        """``gains`` (per-drone for a batch) and ``wind_of`` (the runs' winds as one) come
        from ``sim.batch``; a single run uses its config's gains and its own wind."""
        self.runs, self._made_with = runs, (gains, wind_of)
        cfg = runs[0].cfg
        self.cfg, self.ids, self.seed = cfg, runs[0].ids, runs[0].seed
        sizes = [len(r.specs) for r in runs]
        self.run_starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self.paths = PathSet([s for r in runs for s in r.specs])
        edges = [(a + o, b + o) for r, o in zip(runs, self.run_starts, strict=True)
                 for a, b in r.edges]
        self.edge_counts = np.array([len(r.edges) for r in runs])
        self.layout = EdgeLayout(self.paths.n, edges)
        self.gains = cfg.gains.gains() if gains is None else gains
        self.dt = cfg.sim.dt_s
        self.kernels = compiled.kernels(self.paths.n) if kernels is None else kernels
        self.guidance = FormationGuidance(self.paths, self.layout, self.gains, self.dt,
                                          self.kernels)
        # the meeting law plans on each drone's speed curve, flown before the run
        self.needs_curves = self.guidance.law.name == "meeting"
        drawn = [r.draw(PathSet(r.specs)) for r in runs]
        px, py, theta, offsets = (np.concatenate([d[k] for d in drawn]) for k in range(4))
        winds = [d[4] for d in drawn]
        wind = winds[0] if wind_of is None else wind_of(winds)
        sim = cfg.sim
        self.plant = Unicycles(px, py, theta, self.gains.v + offsets, wind,
                               sim.omega_limit_radps, sim.integrator,
                               compiled.compiled_like(self.kernels, unicycle_step))
        self._k = 0  # index of the next tick
        self._relay = None  # (layout, NeighbourValues buffers, relay kernel)

    def _neighbours(self) -> NeighbourValues:
        g, lay = self.guidance, self.layout
        other = lay.other
        law = g.law
        if law.name == "paper":
            return NeighbourValues(g.x_bar[other])
        if law.name == "meeting":  # zero-delay too: last tick's estimates
            echo = lay.other_ext[law.via[other]] == lay.owner[:, None]
            return NeighbourValues(g.x_bar[other], plan=law.est[other], plan_echo=echo)
        buf = self._relay
        if buf is None or buf[0] is not lay:
            e = other.size
            buf = self._relay = (lay, NeighbourValues(np.zeros(e), None, np.zeros(e),
                                                      np.zeros(e), np.zeros(e),
                                                      np.zeros(e, bool)),
                                 compiled.compiled_like(self.kernels, relay_ideal))
        _, nb, relay = buf
        relay(g.x_bar, law.rear, law.rear_rate, law.rear_age, law.via, other, lay.owner,
              lay.other_ext, self.dt, self.gains.advance_floor, nb.x_bar, nb.rear,
              nb.rear_rate, nb.rear_age, nb.rear_echo)
        return nb

    @property
    def t_s(self) -> float:
        """Simulated time of the next tick [s]."""
        return self._k * self.dt

    def run(self, duration_s: float | None = None, log_every: int = 10) -> Result:
        """Simulate ``duration_s`` more seconds (default: the config's), logging every
        ``log_every`` ticks. A fresh simulation ticks at t = 0, dt, ..., duration; a further
        call continues the same clock (state and time both carry on)."""
        if len(self.runs) != 1:
            raise ValueError("a batch of runs is flown with run_batch()")
        return self._fly(duration_s, log_every, log=True)[0]

    def run_batch(self, duration_s: float | None = None, log_every: int = 10) -> list[Result]:
        """Every run's Result (no trajectories logged: a batch's would not fit in memory),
        each with the same metrics and summary a single ``run`` gives."""
        return self._fly(duration_s, log_every, log=False)

    def calibrate(self) -> None:
        """Fly every run's drones alone for their speed curves (``sim.calibration``) and
        give them to the meeting law.

        A single config's curves are kept for the process, by the config, the seed and the
        kernels, which decide the legs entirely: a swarm and the batch it is compared with,
        built from one config, fly them once (wind_mismatch_8: 22 s on this machine)."""
        runs, (gains, wind_of) = self.runs, self._made_with

        def fresh() -> Simulation:
            sim = Simulation.__new__(Simulation)
            sim._setup(runs, gains, wind_of, self.kernels)
            return sim

        key = None
        if len(runs) == 1 and runs[0].configured and gains is None and wind_of is None:
            key = (runs[0].cfg.model_dump_json(), runs[0].seed, self.kernels.name)
        curves = _CURVES.get(key) if key is not None else None
        if curves is None:
            curves = speed_curves(fresh)
            if key is not None:
                while len(_CURVES) >= CURVES_KEPT:
                    del _CURVES[next(iter(_CURVES))]  # the oldest
                _CURVES[key] = curves
        # no copy: set_curves keeps achieved speeds of its own and a read-only view of the model
        self.guidance.law.set_curves(*curves)
        self.needs_curves = False

    def _fly(self, duration_s, log_every: int, log: bool) -> list[Result]:
        if self.needs_curves:
            self.calibrate()
        duration = self.cfg.sim.duration_s if duration_s is None else duration_s
        steps = round(duration / self.dt) + (1 if self._k == 0 else 0)
        n, n_runs = self.paths.n, len(self.runs)
        n_log = (steps - 1) // log_every + 1
        logs = {k: np.empty((n_log, n)) for k in LOG_FIELDS + EXTRA_FIELDS} if log else {}
        t_log = np.empty(n_log)
        max_gap = np.zeros((n_log + 1, n_runs))  # gaps at the logged steps, plus the last
        lay = self.layout  # may have been replaced (sim.bounds flies drones alone)
        e0, e1 = lay.edges[:, 0], lay.edges[:, 1]
        counts = self.edge_counts if n_runs > 1 else np.array([len(lay.edges)])
        gapped = np.flatnonzero(counts)  # runs with edges
        edge_starts = np.concatenate([[0], np.cumsum(counts)[:-1]])[gapped]

        def run_gaps(x_bar):
            out = np.zeros(n_runs)
            if e0.size:
                out[gapped] = np.maximum.reduceat(np.abs(x_bar[e0] - x_bar[e1]), edge_starts)
            return out

        g, plant, dt = self.guidance, self.plant, self.dt
        starts = self.run_starts
        max_omega = np.zeros(n)
        sat_steps, cap_steps = np.zeros(n, np.int64), np.zeros(n, np.int64)
        any_sat = np.zeros(n_runs, np.int64)
        k0 = self._k
        for k in range(steps):
            t = (k0 + k) * dt
            x, x_bar, x_bar_dot = g.observe(t, plant.px, plant.py)
            vx, vy = plant.velocity()
            omega = g.control(t, dt, vx, vy, self._neighbours())
            if k % log_every == 0:
                j = k // log_every
                t_log[j] = t
                max_gap[j] = run_gaps(x_bar)
                if log:
                    for name, val in (("x_m", plant.px), ("y_m", plant.py), ("heading_rad",
                                      plant.theta), ("x", x), ("x_bar", x_bar), ("phi", g.phi),
                                      ("gamma", g.gamma), ("amplitude", g.amplitude),
                                      ("e", g.e), ("x_bar_dot_d", g.x_bar_dot_d),
                                      ("omega", omega), ("x_bar_dot", x_bar_dot)):
                        logs[name][j] = val
            plant.step(omega, dt)  # after the last tick too: the state is ready for the next
            np.maximum(max_omega, np.abs(omega), out=max_omega)
            cap_steps += g.capped
            if plant.omega_limit is not None and plant.saturated.any():
                sat_steps += plant.saturated
                any_sat += np.logical_or.reduceat(plant.saturated, starts)
        self._k = k0 + steps
        final = np.abs(g.x_bar[e0] - g.x_bar[e1])
        gap_t = np.append(t_log, (k0 + steps - 1) * dt)
        max_gap[-1] = run_gaps(g.x_bar)
        if t_log[-1] == gap_t[-1]:  # the last step was logged already
            max_gap, gap_t = max_gap[:-1], gap_t[:-1]
        out = []
        ends = np.append(starts[1:], n)
        edge_ends = np.cumsum(counts)
        for r, run in enumerate(self.runs):
            d, de = slice(starts[r], ends[r]), slice(edge_ends[r] - counts[r], edge_ends[r])
            res = Result(run.ids, lay.edges[de] - starts[r], dt, t_log,
                         logs, max_gap[:, r].copy(), gap_t,
                         float(max_omega[d].max()), float(sat_steps[d].sum()) * dt,
                         float(any_sat[r]) * dt,
                         final[de],
                         capped_drone_s=float(cap_steps[d].sum()) * dt)
            res.summary = summarise(res)
            out.append(res)
        return out


def relay_ideal(x_bar, rear, rear_rate, rear_age, via, other, owner, other_ext, dt_s: float,
                floor: float, nb_x_bar, nb_rear, nb_rate, nb_age, nb_echo) -> None:
    """The simulator's zero-delay relay for the ``rearmost`` law, into the entry buffers
    ``nb_*`` in place: each entry gets its neighbour ``other``'s x_bar of this tick and its
    rearmost estimate of the previous one, advanced by one step (``advance_estimate``), and
    whether that neighbour took its estimate from the entry's owner (``via``; -1, its own
    x_bar, never: ``other_ext`` is ``EdgeLayout.other_ext``). A kernel (arrays in, nothing
    returned), compiled alike with the guidance's (``sim.compiled``)."""
    nb_x_bar[:] = x_bar[other]
    nb_rate[:] = rear_rate[other]
    advanced, age = advance_estimate(rear[other], nb_rate, rear_age[other], dt_s, floor)
    nb_rear[:] = advanced
    nb_age[:] = age
    nb_echo[:] = other_ext[via[other]] == owner


def summarise(res: Result) -> dict:
    """The figures ``fgcs simulate`` prints (all honest functions of the run)."""
    conv = res.converged_at()
    ids = res.ids
    n = len(ids)
    return {
        "drones": n,
        "duration_s": float(res.gap_t_s[-1]),
        "converged_below_1m_at_s": conv,
        "final_max_gap_m": float(res.final_gaps_m.max()) if res.final_gaps_m.size else 0.0,
        "final_gaps_m": {f"{ids[a]}-{ids[b]}": float(gap)
                         for (a, b), gap in zip(res.edges, res.final_gaps_m, strict=True)},
        "max_abs_omega_radps": res.max_abs_omega,
        "omega_saturated_s_per_drone": res.saturated_drone_s / n,
        "omega_saturated_any_s": res.any_saturated_s,
    }
