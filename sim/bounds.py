"""The physical bound on a formation's convergence time, measured on the plant itself.

No controller can make a drone average more than its top speed (amplitude 0) or less than its
average at the amplitude cap, and both depend on the drone's own airspeed and the wind, not on
the model (NOTES.md, "The physical limit of convergence"). So a scenario's bound is read off
the simulator: every drone flown alone for ``CALIBRATION_S``, at A = 0 and at the cap, through
the same plant, wind and guidance. At the end every drone is abreast of every other, so each
pair must close its initial distance D, the one behind at its top speed and the one ahead at
its speed at the cap at best:

    i ahead of k by D  ->  at least  D / (top_k - at_cap_i)

The bound is the longest over all pairs, plus path capture (measured: the calibration's
last time any drone was more than ``CAPTURED_M`` off its path) and one averaging window; ``inf``
if some drone cannot close at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation.config import FormationConfig
from guidance.graph import EdgeLayout
from sim.calibration import CALIBRATION_S
from sim.simulator import Simulation

CAPTURED_M = 2.0


@dataclass(frozen=True)
class Bound:
    time_s: float  # the bound [s]
    top_mps: np.ndarray  # each drone's average path speed at amplitude 0 [m/s]
    at_cap_mps: np.ndarray  # ... at the amplitude cap [m/s]
    pair: tuple[int, int]  # (ahead, behind): the indices of the binding pair
    capture_s: float  # path capture, measured [s]


def speed_alone(cfg: FormationConfig, seed: int, desired_mps: float):
    """(average path speed [m/s], capture time [s]) of every drone flown alone for
    ``CALIBRATION_S`` with the amplitude law asked for the model speed ``desired_mps``
    (``Gains.floor``: the cap; ``Gains.v``: amplitude 0); speeds over the last half."""
    sim = Simulation(cfg, seed)
    n = sim.paths.n
    sim.layout = sim.guidance.layout = EdgeLayout(n, [])
    sim.guidance.law.desired = lambda *a, **k: np.full(n, desired_mps)
    sim.needs_curves = False  # no law flies here
    r = sim.run(CALIBRATION_S)
    k0 = np.searchsorted(r.t_s, CALIBRATION_S / 2)
    speed = (r.logs["x"][-1] - r.logs["x"][k0]) / (r.t_s[-1] - r.t_s[k0])
    off = np.flatnonzero(np.abs(r.logs["phi"]).max(axis=1) > CAPTURED_M)
    return speed, float(r.t_s[off[-1]]) if off.size else 0.0


def convergence_bound(cfg: FormationConfig, seed: int | None = None) -> Bound:
    """The physical bound of ``cfg`` flown with ``seed`` (see the module docstring)."""
    seed = cfg.sim.seed if seed is None else seed
    sim = Simulation(cfg, seed)
    (top, capture), (cap, _) = (speed_alone(cfg, seed, sim.gains.v),
                                speed_alone(cfg, seed, sim.gains.floor))
    x0 = sim.paths.parameter(sim.plant.px, sim.plant.py, None)
    worst, pair = 0.0, (0, 0)
    for i in range(top.size):
        for k in range(top.size):
            lead = x0[i] - x0[k]
            if lead > 0:
                closing = top[k] - cap[i]
                t = math.inf if closing <= 0 else lead / closing
                if t > worst:
                    worst, pair = t, (i, k)
    window = cfg.gains.consensus.window_periods * 2 * math.pi / cfg.gains.w_radps
    return Bound(worst + capture + window, top, cap, pair, capture)
