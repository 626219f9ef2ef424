"""Many formations flown as one simulation: disjoint formations side by side in the same
arrays, each with its own gains, seed, wind and airspeed offsets (a sweep's chunk).

The step loop is ``sim.simulator.Simulation``'s, calling the same guidance functions: the
gains of ``guidance.formation.PER_DRONE_GAINS`` become per-drone arrays, which the guidance
broadcasts. What sets a shape or a filter's constant (``STRUCTURE``: the oscillation
frequency, the window, the laws, the time step...) must be the same for every run of a batch;
``structure_key`` groups runs that may share one.

Each run draws its initial state from its own generator exactly as a single
``Simulation(cfg, seed)`` does, and its gusts from that generator too (drawn ahead in blocks,
the same numbers in the same order), so a run's figures do not depend on its batch.
"""

from __future__ import annotations

import numpy as np

from formation.config import FormationConfig
from guidance.formation import PER_DRONE_GAINS, Gains
from guidance.kernels import Kernels
from sim.dynamics import Wind
from sim.simulator import RunSetup, Simulation

GUST_BLOCK = 512  # steps of gusts drawn ahead per run


def structure_key(cfg: FormationConfig) -> tuple:
    """What every run of one batch shares: the gains outside ``PER_DRONE_GAINS`` and the
    simulation settings that are not per drone. Paths, graphs, N, seeds, wind and gusts,
    airspeed offsets and the per-drone gains may differ."""
    g, s = cfg.gains.gains(), cfg.sim
    fixed = tuple((k, getattr(g, k)) for k in Gains.__dataclass_fields__
                  if k not in PER_DRONE_GAINS)
    return (*fixed, ("dt_s", s.dt_s), ("duration_s", s.duration_s),
            ("integrator", s.integrator), ("omega_limit", s.omega_limit_radps))


class BatchWind:
    """The runs' winds as one: steady wind per drone plus each run's own OU gusts, stepped
    as ``sim.dynamics.Wind.step`` steps them (same formula, same draws)."""

    def __init__(self, winds: list[Wind]) -> None:
        self.winds = winds
        self.n = sum(w.n for w in winds)
        sizes = [w.n for w in winds]
        self.steady_x = np.repeat([w.steady[0] for w in winds], sizes)
        self.steady_y = np.repeat([w.steady[1] for w in winds], sizes)
        self.gusty = [w for w in winds if w.std]
        if self.gusty:  # gust entries per run: 1 (shared) or its n (per drone)
            k = np.array([w.gx.size for w in winds])
            self._k = k
            self.gx = np.concatenate([w.gx for w in winds])
            self.gy = np.concatenate([w.gy for w in winds])
            # which gust entry each drone feels
            first = np.concatenate([[0], np.cumsum(k)[:-1]])
            self._of = np.concatenate([f + (np.arange(n) if kk == n else np.zeros(n, int))
                                       for f, kk, n in zip(first, k, sizes, strict=True)])
            self._block: np.ndarray | None = None
            self._row = GUST_BLOCK
            self._dt = None
        self._sum()

    def _sum(self) -> None:
        if self.gusty:
            self.wx = self.steady_x + self.gx[self._of]
            self.wy = self.steady_y + self.gy[self._of]
        else:
            self.wx, self.wy = self.steady_x, self.steady_y

    def _draw(self) -> None:
        """GUST_BLOCK steps of every run's two draws of ``standard_normal(k)`` (x then y),
        laid out as Wind.step would draw them one step at a time."""
        blocks = []
        for w in self.winds:
            k = w.gx.size
            if w.std:
                blocks.append(w.rng.standard_normal((GUST_BLOCK, 2, k)))
            else:
                blocks.append(np.zeros((GUST_BLOCK, 2, k)))
        self._block = np.concatenate(blocks, axis=2)
        self._row = 0

    def step(self, dt_s: float) -> None:
        if not self.gusty:
            return
        if dt_s != self._dt:
            a = np.array([np.exp(-dt_s / w.tau) if w.std else 1.0 for w in self.winds])
            s = np.array([w.std * np.sqrt(1.0 - ai * ai) if w.std else 0.0
                          for w, ai in zip(self.winds, a, strict=True)])
            self._a, self._s = np.repeat(a, self._k), np.repeat(s, self._k)
            self._dt = dt_s
        if self._row == GUST_BLOCK:
            self._draw()
        noise = self._block[self._row]
        self._row += 1
        self.gx = self._a * self.gx + self._s * noise[0]
        self.gy = self._a * self.gy + self._s * noise[1]
        self._sum()


def batch_gains(runs: list[RunSetup]) -> Gains:
    """One Gains for the batch: per-drone arrays where the runs differ (``PER_DRONE_GAINS``;
    the amplitude cap resolved to metres), scalars where all agree."""
    each = [r.cfg.gains.gains() for r in runs]
    sizes = [len(r.specs) for r in runs]
    values = {}
    for name in Gains.__dataclass_fields__:
        if name == "a_max":
            col = [g.amplitude_cap for g in each]
        else:
            col = [getattr(g, name) for g in each]
        if name in PER_DRONE_GAINS and any(c != col[0] for c in col):
            values[name] = np.repeat(np.asarray(col, float), sizes)
        else:
            values[name] = getattr(each[0], name)
    return Gains(**values)


def batch(runs: list[tuple[FormationConfig, int]], kernels: Kernels | None = None
          ) -> Simulation:
    """One Simulation of ``runs`` ((config, seed) pairs of one ``structure_key``);
    ``kernels`` as for ``Simulation``."""
    if not runs:
        raise ValueError("a batch needs at least one run")
    keys = {structure_key(c) for c, _ in runs}
    if len(keys) > 1:
        raise ValueError("the runs of one batch must share their structure (sim.batch."
                         "structure_key): group them first")
    setups = [RunSetup.of(c, s) for c, s in runs]
    sim = Simulation.__new__(Simulation)
    sim._setup(setups, gains=batch_gains(setups) if len(setups) > 1 else None,
               wind_of=BatchWind if len(setups) > 1 else None, kernels=kernels)
    return sim
