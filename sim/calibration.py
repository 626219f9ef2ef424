"""Each drone's speed curve, flown alone: what the ``meeting`` law must know before it plans.

A curve is the average path speed a drone achieves [m/s] at each of ``CURVE_POINTS`` model
speeds asked of its amplitude law, from the cap's (``Gains.floor``) to v: the plan asks each
drone for an achieved speed, and only the drone's own curve says which model speed gives it
(``guidance.meeting``: in a crosswind the oscillation costs more than the model says, and not
in proportion). Every drone is flown alone through the same plant, wind and guidance as its
flight, for ``CALIBRATION_S`` at each point, as a calibration leg would fly it on a real
airframe; the speed is the distance covered over the last half, over that time (as
``sim.bounds`` measures the bound's two ends). All runs of a batch and all drones are flown at
once: the drones are alone (no edges), the runs side by side.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from guidance.graph import EdgeLayout

CALIBRATION_S = 80.0  # each drone alone at each point; speeds over the last half
CURVE_POINTS = 9


def speed_curves(fresh: Callable[[], object],
                 points: int = CURVE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(model speeds (K, N), achieved speeds (K, N)) [m/s] of every drone of the simulation
    that ``fresh`` builds anew at each call (``sim.simulator.Simulation`` of the runs to
    calibrate, before its first tick); each drone's model speeds run from its floor to v."""
    model = achieved = None
    for k in range(points):
        sim = fresh()
        n = sim.paths.n
        if model is None:
            g = sim.gains
            lo, hi = np.broadcast_to(g.floor, (n,)), np.broadcast_to(g.v, (n,))
            model = lo + np.linspace(0.0, 1.0, points)[:, None] * (hi - lo)
            achieved = np.empty((points, n))
        sim.needs_curves = False  # no law flies here
        sim.layout = sim.guidance.layout = EdgeLayout(n, [])
        sim.guidance.law.desired = lambda *a, m=model[k], **kw: m
        sim.run_batch(CALIBRATION_S / 2)
        x_half = sim.guidance.x.copy()
        sim.run_batch(CALIBRATION_S / 2)
        achieved[k] = (sim.guidance.x - x_half) / (CALIBRATION_S / 2)
    return model, achieved
