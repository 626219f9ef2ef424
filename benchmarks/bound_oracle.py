"""What the physical bound leaves to any law: a centralised plan flying the bound's own plan.

Run: ``python benchmarks/bound_oracle.py [--seeds 0,1,..] [--horizons 10,15,20]
[--signals x_bar,x] [--knows plant|wind|ends|own]`` (the README's figures: the defaults,
about 25 min; then ``--signals "x_bar + lag" --horizons 15,20 --seeds 1,5,7,8`` with each
``--knows``).

``sim.bounds`` gives each seed of a scenario its physical bound: path capture, plus the time
the pair that must close the most ground needs at its fastest closing speed (the one behind at
its top speed, the one ahead at its speed at the amplitude cap), plus one averaging window.
The issue asks the product's law to converge within 1.5x that bound on wind_mismatch_8. This
script asks what a controller would need to: it replaces every drone's law by one
centralised plan that sees every drone's signal at once (no relay) and knows each drone's
speeds to the degree ``--knows`` says. It is a measurement, not a law of the product.

The plan, recomputed every tick from the signal ``y`` (remaining time ``tau``)::

    tau  = max(max over pairs i ahead of k of (y_i - y_k) / (top_k - cap_i), horizon_s)
    lo   = max_i (y_i + cap_i tau),   hi = min_i (y_i + top_i tau)     (lo <= hi: reachable)
    X    = clip(median(y) + min(top) tau, lo, hi)                      (the meeting point)
    u_i  = clip((X - y_i) / tau, cap_i, top_i)                         (achieved speed asked)

so while the formation is apart every drone flies the bound's plan (the binding pair at its
extremes, everyone else to the same meeting point), and once within ``horizon_s`` of meeting
it is a proportional law of slope 1 / horizon_s about the pack's median moving at the slowest
drone's top speed. What it knows of the speeds (``--knows``):

- ``plant``: each drone's own plant curve, flown alone (``sim.bounds.speed_alone``) at
  ``CURVE_POINTS`` model speeds from floor to v; u_i is asked of the amplitude law through
  it for the first ``LEARN_S`` seconds and through the learned speed factor after (a curve
  flown alone misses the formation's amplitude history by a little). An oracle.
- ``wind``: the same from the wind triangle, each drone's true airspeed and the steady wind
  (``wind_curves``): what an airspeed-and-wind estimator could know at best.
- ``ends``: only the plant's top and cap speeds (``sim.bounds``), u_i asked as u / rho.
- ``own``: only what each drone's speed factor rho says (top rho v, cap rho floor), as the
  product's law knows it.

Signals: ``x_bar`` (the window average the drones relay), ``x_bar + lag`` (x_bar + x_bar_dot
T / 2: the window's lag extrapolated away, which every drone can compute) and ``x`` (the
instantaneous path parameter, ripple and all). Convergence is judged as everywhere else:
every neighbour gap of x_bar below 1 m for good (``Result.converged_at``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from formation.config import load_config  # noqa: E402
from guidance.amplitude import amplitude  # noqa: E402
from sim.bounds import Bound, convergence_bound, speed_alone  # noqa: E402
from sim.simulator import Simulation  # noqa: E402

LEARN_S = 60.0  # the plant's speeds map u to the model until then, the learned rho after
CURVE_POINTS = 9  # model speeds between floor and v at which each drone's plant is flown alone
SIGNALS = ("x_bar", "x_bar + lag", "x")
KNOWS = {"plant": "the plant's speeds", "wind": "the wind triangle's speeds",
         "ends": "the plant's top and cap speeds", "own": "each drone's own rho"}


def speed_curves(cfg, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(model speeds (K,), each drone's plant speed at each (K, N)) [m/s], flown alone."""
    sim = Simulation(cfg, seed)
    model = np.linspace(sim.gains.floor, sim.gains.v, CURVE_POINTS)
    return model, np.array([speed_alone(cfg, seed, float(m))[0] for m in model])


def wind_curves(cfg, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``speed_curves`` as the wind triangle predicts them from each drone's true airspeed
    V_a and the steady wind W (lines only): at amplitude A (the amplitude law's own, for the
    model speed asked) the drone must fly gamma_dot - W_left across its line and has
    sqrt(V_a^2 - (gamma_dot - W_left)^2) left along it (none where it cannot), averaged over
    the oscillation's phase, plus the wind along the line."""
    sim = Simulation(cfg, seed)
    g = sim.gains
    model = np.linspace(g.floor, g.v, CURVE_POINTS)
    amp, _ = amplitude(model, g.v, g.w, g.amplitude_law, g.k_a, g.amplitude_cap)
    phase = np.linspace(0.0, 2 * np.pi, 721)[:-1]
    wx, wy = cfg.sim.wind.east_mps, cfg.sim.wind.north_mps
    plant = np.empty((model.size, len(cfg.drones)))
    for i, d in enumerate(cfg.drones):
        if d.path.type != "line":
            raise SystemExit("wind_curves: lines only")
        h = d.path.heading_rad
        along, left = wx * math.cos(h) + wy * math.sin(h), -wx * math.sin(h) + wy * math.cos(h)
        va = g.v + d.airspeed_offset_mps
        for k, a in enumerate(amp):
            cross = a * g.w * np.cos(phase) - left
            plant[k, i] = np.sqrt(np.maximum(va ** 2 - cross ** 2, 0.0)).mean() + along
    return model, plant


def fly_oracle(cfg, seed: int, bound: Bound, curves, signal: str, horizon_s: float,
               duration_s: float, knows: str = "plant") -> float | None:
    """Convergence time [s, sim clock] of ``cfg`` flown by the centralised plan. ``knows``:
    "plant" (each drone's speeds as ``sim.bounds`` and ``speed_curves`` measured them),
    "wind" (as ``wind_curves`` predicts them: ``curves`` are those), "ends" (the plant's
    top and cap speeds, u asked as u / rho from the start) or "own" (only what each drone's
    speed factor rho says: top rho v, cap rho floor, u / rho)."""
    sim = Simulation(cfg, seed)
    model_k, plant_kn = curves
    g, law, guidance = sim.gains, sim.guidance.law, sim.guidance
    plant_top, plant_cap = bound.top_mps, bound.at_cap_mps
    if knows == "wind":
        plant_top, plant_cap = plant_kn[-1], plant_kn[0]
    lag_s = guidance.average.window_s / 2  # the window's lag T / 2 [s]
    law_desired = law.desired
    clock = {"t_s": 0.0}

    def desired(x_bar, x_bar_dot, nb, dt_s, rho=None):
        law_desired(x_bar, x_bar_dot, nb, dt_s, rho)  # keeps the law's own state going
        clock["t_s"] += dt_s
        top, cap = plant_top, plant_cap
        y = {"x_bar": x_bar, "x_bar + lag": x_bar + x_bar_dot * lag_s,
             "x": guidance.x}[signal]
        if knows == "own":
            top, cap = rho * g.v, rho * g.floor
        ahead = y[:, None] - y[None, :]
        tau = max(float(np.where(ahead > 0, ahead / (top[None, :] - cap[:, None]),
                                 0.0).max()), horizon_s)
        lo, hi = (y + cap * tau).max(), (y + top * tau).min()
        meet = min(max(float(np.median(y)) + top.min() * tau, lo), hi)
        u = np.clip((meet - y) / tau, cap, top)
        if knows in ("plant", "wind") and (rho is None or clock["t_s"] < LEARN_S):
            model = np.array([np.interp(u[i], np.maximum.accumulate(plant_kn[:, i]), model_k)
                              for i in range(u.size)])
        else:
            model = u / rho
        return np.clip(model, g.floor, g.v)

    law.desired = desired
    return sim.run(duration_s, log_every=10).converged_at()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "wind_mismatch_8.yaml"))
    ap.add_argument("--seeds", default="0,1,2,3,4,5,6,7,8,9")
    ap.add_argument("--horizons", default="10,15,20", help="horizon_s values; the best counts")
    ap.add_argument("--duration", type=float, default=400.0)
    ap.add_argument("--signals", default=",".join(SIGNALS))
    ap.add_argument("--knows", choices=tuple(KNOWS), default="plant")
    args = ap.parse_args()
    cfg = load_config(args.config)
    seeds = [int(s) for s in args.seeds.split(",")]
    horizons = [float(h) for h in args.horizons.split(",")]
    signals = [s for s in SIGNALS if s in args.signals.split(",")]
    print(f"{cfg.name}: convergence time [s] (/ bound); the plan knowing "
          f"{KNOWS[args.knows]}, the best over horizon_s {horizons}")
    print("| seed | bound [s] | the product's law | " + " | ".join(
        f"plan on {s}" for s in signals) + " |")
    print("|---:|---:|---:|" + "---:|" * len(signals))
    for seed in seeds:
        bound = convergence_bound(cfg, seed)
        curves = (wind_curves if args.knows == "wind" else speed_curves)(cfg, seed)
        law_t = Simulation(cfg, seed).run(args.duration, log_every=10).converged_at()
        cells = []
        for signal in signals:
            times = [fly_oracle(cfg, seed, bound, curves, signal, h, args.duration,
                                args.knows) for h in horizons]
            done = [t for t in times if t is not None]
            cells.append(min(done) if done else None)

        def cell(t, bound_s=bound.time_s):
            return "never" if t is None else f"{t:.1f} ({t / bound_s:.2f} ×)"

        print(f"| {seed} | {bound.time_s:.1f} | {cell(law_t)} | "
              + " | ".join(cell(t) for t in cells) + " |", flush=True)


if __name__ == "__main__":
    main()
