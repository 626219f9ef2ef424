"""``fgcs sweep report DIR``: one self-contained HTML page of a sweep's results.

What it shows, from the rows alone (``sim.sweep.runner``):

- the best settings: each setting (the axis values, over its seeds) ranked by how many seeds
  converged, then its worst seed's convergence time, then its worst residual;
- per axis, the worst seed's convergence time of the best and of the median setting of the
  other axes, against its values (what the axis allows at best, and typically);
- per pair of axes, a heatmap of the best such time and of the share of runs converged.

A run that never converged counts as its duration in medians and worsts (and says so). The
figures are also written as PNG files to ``DIR/figures/``.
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


def _slug(title: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in title.split(":")[0])[:80].strip("_")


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
        at = [[st for st in table if st["values"][a] == v] for v in vals]
        best = [min(st["worst_s"] for st in sts) for sts in at]
        med = [float(np.median([st["worst_s"] for st in sts])) for sts in at]
        fig, ax = plt.subplots(figsize=(5, 3.2))
        x = np.arange(len(vals))
        ax.plot(x, best, "o-", label="best setting")
        ax.plot(x, med, "s--", label="median setting")
        ax.axhline(duration, color="grey", lw=0.8, ls=":", label="never (duration)")
        ax.set_xticks(x, [_label(v) for v in vals], rotation=30 if len(vals) > 6 else 0)
        ax.set_xlabel(a)
        ax.set_ylim(0, duration * 1.05)
        ax.set_ylabel("worst seed: converged [s]")
        ax.legend(fontsize=8)
        figures.append((f"worst seed's convergence time against {a}: the best and the median "
                        "setting of the other axes", _png(fig)))
        plt.close(fig)
    for a, b in list(itertools.combinations(axes, 2))[:MAX_PAIRS]:
        va, vb = _order(r[a] for r in rows), _order(r[b] for r in rows)
        best = np.full((len(vb), len(va)), np.nan)
        share = np.full((len(vb), len(va)), np.nan)
        for i, y in enumerate(vb):
            for j, x in enumerate(va):
                sts = [st for st in table if st["values"][a] == x and st["values"][b] == y]
                if sts:
                    best[i, j] = min(st["worst_s"] for st in sts)
                    share[i, j] = (sum(st["converged"] for st in sts)
                                   / sum(st["seeds"] for st in sts))
        fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
        for ax, data, title, cmap in (
                (axs[0], best, "worst seed, best setting of the others [s]", "viridis_r"),
                (axs[1], share, "share of runs converged", "RdYlGn")):
            im = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap)
            ax.set_xticks(range(len(va)), [_label(v) for v in va], rotation=30)
            ax.set_yticks(range(len(vb)), [_label(v) for v in vb])
            ax.set_xlabel(a)
            ax.set_ylabel(b)
            ax.set_title(title, fontsize=9)
            lo, hi = np.nanmin(data), np.nanmax(data)
            for (i, j), v in np.ndenumerate(data):
                if not math.isnan(v):  # dark text on the light end of viridis_r
                    light = data is not best or hi == lo or (v - lo) / (hi - lo) < 0.5
                    ax.text(j, i, f"{v:.0f}" if data is best else f"{v:.0%}", ha="center",
                            va="center", fontsize=7, color="black" if light else "white")
            fig.colorbar(im, ax=ax)
        figures.append((f"{a} x {b}", _png(fig)))
        plt.close(fig)
    folder = out / "figures"  # the same figures as files, for papers and READMEs
    folder.mkdir(exist_ok=True)
    for title, src in figures:
        (folder / f"{_slug(title)}.png").write_bytes(base64.b64decode(src.split(",", 1)[1]))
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
