"""``fgcs reproduce``: PNG figures reproducing the paper's (fig_A, fig_sim, problem_fig)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from formation.config import load_config
from guidance import amplitude as amp
from sim.output import replacing
from sim.simulator import Result, Simulation

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def fig_a(path: Path, v: float = 16.0, k_a: float = 1.35) -> Path:
    """fig_A: amplitude against average parametric velocity, exact points and the k_A law."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for w, colour in zip((0.4, 0.6, 0.8, 1.0), ("C0", "C1", "C2", "C3"), strict=True):
        a = np.linspace(0.0, v / w, 25)
        ax.plot(amp.average_velocity(a, v, w), a, "o", color="red", ms=3)
        xd = np.linspace(2 * v / np.pi, v, 200)
        ax.plot(xd, np.minimum(amp.amplitude_k_a(xd, v, w, k_a), v / w), color=colour,
                label=f"w = {w} rad/s: k_A = {k_a} (fit {amp.fit_k_a(v, w):.3f})")
        ax.plot(xd, amp.amplitude_exact(xd, v, w), "--", color=colour, lw=0.8)
    ax.set_xlabel(r"average parametric velocity $\dot{\bar x}$ [m/s]")
    ax.set_ylabel("amplitude A [m]")
    ax.set_title(f"fig_A, v = {v} m/s: exact (2v/pi)E((Aw/v)^2) (red, dashed) vs A_i")
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path, 120)
    return path


def _edge_gaps(res: Result) -> np.ndarray:
    xb = res.logs["x_bar"]
    return np.abs(xb[:, res.edges[:, 0]] - xb[:, res.edges[:, 1]])


def fig_sim(res: Result, path: Path, title: str, v: float) -> Path:
    """fig_sim panels: tracks, consensus error (log), A_i, x_bar_dot vs x_bar_dot_d, phi."""
    fig = plt.figure(figsize=(13, 7.5))
    grid = fig.add_gridspec(2, 6)
    ax = fig.add_subplot(grid[0, :4])
    for k, i in enumerate(res.ids):
        ax.plot(res.logs["x_m"][:, k], res.logs["y_m"][:, k], lw=0.7, label=f"{i}")
        ax.plot(res.logs["x_m"][-1, k], res.logs["y_m"][-1, k], "k>", ms=4)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title(title)
    ax.legend(ncol=8, fontsize=7, loc="upper left")
    t = res.t_s
    ax = fig.add_subplot(grid[0, 4:])
    gaps = _edge_gaps(res)
    for j, (a, b) in enumerate(res.edges):
        ax.semilogy(t, np.maximum(gaps[:, j], 1e-4), lw=0.8,
                    label=f"{res.ids[a]}-{res.ids[b]}")
    ax.axhline(1.0, color="k", ls=":", lw=0.8)
    conv = res.converged_at()
    if conv is not None:
        ax.axvline(conv, color="k", ls="--", lw=0.8)
    ax.set_title("consensus error |x_bar_i - x_bar_j| [m]")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=6, ncol=2)
    panels = (("amplitude", "A_i [m]"), ("x_bar_dot", "x_bar_dot (solid), x_bar_dot_d (dashed)"),
              ("phi", "phi [m]"))
    for col, (name, label) in enumerate(panels):
        ax = fig.add_subplot(grid[1, 2 * col: 2 * col + 2])
        for k in range(len(res.ids)):
            line, = ax.plot(t, res.logs[name][:, k], lw=0.7)
            if name == "x_bar_dot":
                ax.plot(t, res.logs["x_bar_dot_d"][:, k], "--", lw=0.6, color=line.get_color())
        if name == "x_bar_dot":
            ax.set_ylim(0.55 * v, 1.05 * v)
        ax.set_title(label)
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    _save(fig, path, 110)
    return path


def problem_fig(left: Result, right: Result, path: Path) -> Path:
    """problem_fig: delta formation on lines (left), parallel flight on ellipses (right)."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, res, title in ((axes[0], left, "delta_3"), (axes[1], right, "ellipses_3")):
        n_t = res.t_s.size
        for k, i in enumerate(res.ids):
            ax.plot(res.logs["x_m"][:, k], res.logs["y_m"][:, k], lw=0.6, label=f"drone {i}")
        for j in np.linspace(n_t // 2, n_t - 1, 4).astype(int):  # formation snapshots
            xs, ys = res.logs["x_m"][j], res.logs["y_m"][j]
            ax.plot(np.append(xs, xs[0]), np.append(ys, ys[0]), "k-", lw=0.6)
            ax.plot(xs, ys, "k.", ms=5)
        conv = res.converged_at()
        ax.set_title(f"{title}: gaps < 1 m after {conv:.0f} s" if conv is not None else title)
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path, 110)
    return path


def _save(fig, path: Path, dpi: int) -> None:
    """The figure as a PNG at ``path``, whole or not at all (``sim.output.replacing``)."""
    try:
        with replacing(path) as part:
            fig.savefig(part, dpi=dpi)
    finally:
        plt.close(fig)


def reproduce(out: Path, seed: int = 0) -> list[Path]:
    """Write every figure into ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    written = [fig_a(out / "fig_A.png")]
    paper = load_config(CONFIGS / "paper_sim_8.yaml")
    res = Simulation(paper, seed).run(400.0, log_every=10)
    written.append(fig_sim(res, out / "fig_sim_paper.png",
                           f"paper_sim_8 (published law), seed {seed}, 400 s", paper.gains.v_mps))
    default = load_config(CONFIGS / "default_8.yaml")
    res = Simulation(default, seed).run(120.0, log_every=10)
    written.append(fig_sim(res, out / "fig_sim_default.png",
                           f"default_8 (rearmost law), seed {seed}, 120 s", default.gains.v_mps))
    left = Simulation(load_config(CONFIGS / "delta_3.yaml"), seed).run(log_every=10)
    right = Simulation(load_config(CONFIGS / "ellipses_3.yaml"), seed).run(log_every=10)
    written.append(problem_fig(left, right, out / "problem_fig.png"))
    return written
