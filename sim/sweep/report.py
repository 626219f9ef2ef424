"""``fgcs sweep report DIR``: one self-contained HTML page of a sweep's results.

What it shows, from the rows alone (``sim.sweep.runner``):

- the best settings: each setting (the axis values, over its seeds) ranked by how many seeds
  converged, then its worst seed's convergence time, then its worst residual;
- per axis, the median and worst convergence time over everything else, against its values;
- per pair of axes, a heatmap of the median convergence time and of the share converged.

A run that never converged counts as its duration in medians and worsts (and says so).
"""

from __future__ import annotations

import base64
import html
import io
import itertools
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from sim.sweep.runner import SweepError, read_rows

BEST = 10
MAX_PAIRS = 6


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _label(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _order(values) -> list:
    vals = sorted(set(values), key=lambda v: (isinstance(v, str), v))
    return vals


def settings_table(rows: list[dict], axes: list[str], duration_s: float) -> list[dict]:
    """One entry per setting, ranked best first (see the module docstring)."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[tuple(r[a] for a in axes)].append(r)
    out = []
    for key, rs in groups.items():
        t = [r["converged_s"] if r["converged"] else duration_s for r in rs]
        out.append({"values": dict(zip(axes, key, strict=True)), "seeds": len(rs),
                    "converged": sum(r["converged"] for r in rs),
                    "worst_s": max(t), "median_s": float(np.median(t)),
                    "worst_residual_m": max(r["residual_rms_m"] for r in rs),
                    "cap_s": float(np.mean([r["cap_s_per_drone"] for r in rs]))})
    out.sort(key=lambda s: (-s["converged"] / s["seeds"], s["worst_s"], s["worst_residual_m"]))
    return out


def write_report(out: Path) -> Path:
    """Write ``out/report.html`` and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    manifest = out / "sweep.json"
    if not manifest.exists():
        raise SweepError(f"{out}: not a sweep results folder (no sweep.json)")
    meta = json.loads(manifest.read_text())
    rows = read_rows(out).to_pylist()
    axes = meta["axes"]
    duration = float(meta["spec"].get("duration_s") or meta["base"]["sim"]["duration_s"])
    for r in rows:
        r["t"] = r["converged_s"] if r["converged"] else duration
    table = settings_table(rows, axes, duration)
    figures = []
    for a in axes:
        vals = _order(r[a] for r in rows)
        med = [np.median([r["t"] for r in rows if r[a] == v]) for v in vals]
        worst = [max(r["t"] for r in rows if r[a] == v) for v in vals]
        fig, ax = plt.subplots(figsize=(5, 3.2))
        x = np.arange(len(vals))
        ax.plot(x, med, "o-", label="median")
        ax.plot(x, worst, "s--", label="worst")
        ax.axhline(duration, color="grey", lw=0.8, ls=":", label="never (duration)")
        ax.set_xticks(x, [_label(v) for v in vals], rotation=30 if len(vals) > 6 else 0)
        ax.set_xlabel(a)
        ax.set_ylim(0, duration * 1.05)
        ax.set_ylabel("converged (< 1 m for good) [s]")
        ax.legend(fontsize=8)
        figures.append((f"convergence time against {a}", _png(fig)))
        plt.close(fig)
    for a, b in list(itertools.combinations(axes, 2))[:MAX_PAIRS]:
        va, vb = _order(r[a] for r in rows), _order(r[b] for r in rows)
        cells = defaultdict(list)
        for r in rows:
            cells[(r[a], r[b])].append(r)
        med = np.full((len(vb), len(va)), np.nan)
        share = np.full((len(vb), len(va)), np.nan)
        for (x, y), rs in cells.items():
            i, j = vb.index(y), va.index(x)
            med[i, j] = np.median([r["t"] for r in rs])
            share[i, j] = np.mean([r["converged"] for r in rs])
        fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
        for ax, data, title, cmap in ((axs[0], med, "median convergence time [s]", "viridis_r"),
                                      (axs[1], share, "share converged", "RdYlGn")):
            im = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap)
            ax.set_xticks(range(len(va)), [_label(v) for v in va], rotation=30)
            ax.set_yticks(range(len(vb)), [_label(v) for v in vb])
            ax.set_xlabel(a)
            ax.set_ylabel(b)
            ax.set_title(title, fontsize=9)
            for (i, j), v in np.ndenumerate(data):
                if not math.isnan(v):
                    ax.text(j, i, f"{v:.0f}" if data is med else f"{v:.0%}", ha="center",
                            va="center", fontsize=7, color="white" if data is med else "black")
            fig.colorbar(im, ax=ax)
        figures.append((f"{a} x {b}", _png(fig)))
        plt.close(fig)
    path = out / "report.html"
    path.write_text(_html(meta, rows, axes, table, figures, duration))
    return path


def _html(meta, rows, axes, table, figures, duration) -> str:
    e = html.escape
    head = "".join(f"<th title='{e(a)}'>{e(a.rsplit('.', 1)[-1])}</th>" for a in axes)
    body = "".join(
        "<tr>" + "".join(f"<td>{e(_label(s['values'][a]))}</td>" for a in axes)
        + f"<td>{s['converged']}/{s['seeds']}</td><td>{s['median_s']:.1f}</td>"
        f"<td>{s['worst_s']:.1f}{'' if s['converged'] == s['seeds'] else ' (never)'}</td>"
        f"<td>{s['worst_residual_m']:.2f}</td><td>{s['cap_s']:.1f}</td></tr>"
        for s in table[:BEST])
    figs = "".join(f"<figure><img src='{src}' alt='{e(t)}'><figcaption>{e(t)}</figcaption>"
                   "</figure>" for t, src in figures)
    conv = sum(r["converged"] for r in rows)
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>sweep {e(meta['name'])}</title>
<style>body{{font:14px system-ui,sans-serif;margin:2em;max-width:1100px}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}
figure{{display:inline-block;margin:1em 1em 0 0}}figcaption{{font-size:12px;color:#555}}</style>
</head><body><h1>Sweep {e(meta['name'])}</h1>
<p>{len(rows)} of {meta['runs']} runs finished ({conv} converged: every neighbour gap below
1 m for good) over {e(', '.join(axes) or 'seeds only')}; base config
<code>{e(meta['base']['name'])}</code>, {duration:.0f} s each; digest {e(meta['digest'])}.
A run that never converged counts as {duration:.0f} s.</p>
<h2>Best settings</h2>
<table><tr>{head}<th>converged</th><th>median [s]</th><th>worst seed [s]</th>
<th>worst residual RMS [m]</th><th>time at the cap [s/drone]</th></tr>{body}</table>
<h2>Figures</h2>{figs}</body></html>"""
