"""Flight reports: the paper's flight-figure panels and a metrics table, as one self-contained
HTML file (figures embedded as PNG) and optionally the PNGs alone.

Input is a table of formation status at ~2 Hz per drone (a recorded session, a replayed tlog,
or the CSV of ``fgcs simulate``): columns t_s, sysid, x_bar_m, amplitude_m, x_bar_dot_d_mps,
groundspeed_mps, lat_deg, lon_deg. Metrics use the simulator's own definitions, so a report
of a simulated run agrees with ``fgcs simulate``'s summary (tested):

- converged at: the first sample time after which every neighbour gap |x̄_i − x̄_j| stays
  below 1 m to the end (None if not below at the end);
- residual after convergence: RMS and largest |x̄_i − x̄_j| over the samples from then on;
- amplitude usage: mean and largest A, and time spent at the cap (A ≥ 99 % of it) per drone.
"""

from __future__ import annotations

import base64
import html
import io
import itertools
from dataclasses import dataclass

import numpy as np

CONVERGED_GAP_M = 1.0


@dataclass
class Series:
    t_s: np.ndarray  # (T,)
    ids: list[int]
    cols: dict[str, np.ndarray]  # name -> (T, N), NaN where a drone has no sample


def from_rows(rows: list[dict]) -> Series:
    """Align rows (one per drone per sample) on their sample times."""
    t = np.array(sorted({round(r["t_s"], 3) for r in rows}))
    ids = sorted({int(r["sysid"]) for r in rows})
    k_t = {v: k for k, v in enumerate(t)}
    k_i = {v: k for k, v in enumerate(ids)}
    names = [n for n in rows[0] if n not in ("t_s", "sysid")] if rows else []
    cols = {n: np.full((t.size, len(ids)), np.nan) for n in names}
    for r in rows:
        a, b = k_t[round(r["t_s"], 3)], k_i[int(r["sysid"])]
        for n in names:
            v = r[n]
            cols[n][a, b] = np.nan if v is None else float(v)
    return Series(t, ids, cols)


def on_drone_clock(rows: list[dict], events: list[dict]) -> tuple[list[dict], list[dict]]:
    """Re-time rows and events from the recording's clock (wall seconds since its start) to
    the drones' (their ``time_boot_ms``): a swarm flown at 5x real time records 1 s of wall
    time per 5 s of flight, and x̄ [m] in drone time divided by wall time read as 5 v.

    Between two recording instants the flight advanced the median over drones of their boot
    clocks' advance (a drone that rebooted or was not sampled at both is left out; none: the
    wall's span). Rates (x̄̇) and every time axis of the report are then in flight seconds."""
    by_drone: dict[int, list[tuple[float, float]]] = {}
    for r in rows:
        if r.get("time_boot_ms") is not None:
            by_drone.setdefault(int(r["sysid"]), []).append((r["t_s"], r["time_boot_ms"] / 1e3))
    ticks = np.array(sorted({r["t_s"] for r in rows}))
    if ticks.size < 2:
        return rows, events
    steps = [[] for _ in range(ticks.size - 1)]
    k_of = {t: k for k, t in enumerate(ticks)}
    for samples in by_drone.values():
        samples.sort()
        for (t0, b0), (t1, b1) in itertools.pairwise(samples):
            if b1 > b0 and k_of[t1] == k_of[t0] + 1:
                steps[k_of[t0]].append(b1 - b0)
    wall = np.diff(ticks)
    advance = np.array([float(np.median(s)) if s else w for s, w in zip(steps, wall,
                                                                         strict=True)])
    flight = np.concatenate([[0.0], np.cumsum(advance)])
    out = [{**r, "t_s": float(flight[k_of[r["t_s"]]])} for r in rows]
    ev = [{**e, "t_s": float(np.interp(e["t_s"], ticks, flight))} for e in events]
    return out, ev


def metrics(s: Series, edges: list[tuple[int, int]], amplitude_cap_m: float) -> dict:
    k = {v: i for i, v in enumerate(s.ids)}
    xb = s.cols["x_bar_m"]
    err = np.stack([xb[:, k[a]] - xb[:, k[b]] for a, b in edges], axis=1) if edges else \
        np.zeros((s.t_s.size, 0))
    gap = np.abs(err).max(axis=1) if edges else np.zeros(s.t_s.size)
    above = np.flatnonzero(~(gap < CONVERGED_GAP_M))
    conv = (float(s.t_s[0]) if above.size == 0 else None if above[-1] == gap.size - 1
            else float(s.t_s[above[-1] + 1]))
    after = err[s.t_s >= conv] if conv is not None else err[:0]
    amp = s.cols["amplitude_m"]
    dt = np.diff(s.t_s, append=s.t_s[-1]) if s.t_s.size else s.t_s
    at_cap = ((amp >= 0.99 * amplitude_cap_m) * dt[:, None]).sum(axis=0)
    return {
        "converged_below_1m_at_s": conv,
        "duration_s": float(s.t_s[-1] - s.t_s[0]) if s.t_s.size else 0.0,
        "residual_rms_m": float(np.sqrt(np.nanmean(after ** 2))) if after.size else None,
        "residual_max_m": float(np.nanmax(np.abs(after))) if after.size else None,
        "final_gaps_m": {f"{a}-{b}": float(abs(err[-1, j])) for j, (a, b) in enumerate(edges)},
        "amplitude_mean_m": float(np.nanmean(amp)),
        "amplitude_max_m": float(np.nanmax(amp)),
        "time_at_cap_s": {str(i): float(at_cap[k[i]]) for i in s.ids},
        "loss_pct": _last_per_drone(s, "loss_pct"),
        "edge_errors": err,
    }


def _last_per_drone(s: Series, name: str) -> dict[str, float | None]:
    """The last recorded value of a cumulative column per drone (None where never known)."""
    col = s.cols.get(name)
    out: dict[str, float | None] = {}
    for j, i in enumerate(s.ids):
        known = np.flatnonzero(~np.isnan(col[:, j])) if col is not None else np.zeros(0, int)
        out[str(i)] = float(col[known[-1], j]) if known.size else None
    return out


def from_session_start(rows: list[dict], events: list[dict]) -> tuple[list[dict], list[dict]]:
    """Shift times so the session starts at 0 s: an alert raised before the first status
    sample (a link down at start) read as a negative time."""
    known = [e["t_s"] for e in events if e.get("t_s") is not None]
    start = min([r["t_s"] for r in rows] + known)
    if start >= 0:
        return rows, events
    return ([{**r, "t_s": r["t_s"] - start} for r in rows],
            [{**e, "t_s": None if e.get("t_s") is None else e["t_s"] - start} for e in events])


def alert_spans(events: list[dict]) -> list[dict]:
    """Alerts as spans: {text, sysid, raised_s, cleared_s (None: still up at the end)}, from
    the station's ``alert`` events ("raised: ...", "cleared: ...")."""
    spans, open_ = [], {}
    for e in events:
        if e["kind"] != "alert":
            continue
        what, _, text = e["text"].partition(": ")
        if what == "raised":
            open_[text] = {"text": text, "sysid": e["sysid"], "raised_s": e["t_s"],
                           "cleared_s": None}
            spans.append(open_[text])
        elif what == "cleared" and text in open_:
            open_.pop(text)["cleared_s"] = e["t_s"]
    return spans


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def figures(s: Series, edges, v_mps: float, paths_enu, home) -> dict[str, bytes]:
    """The flight figure's panels as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pymap3d

    out = {}
    m = metrics(s, edges, np.inf)
    tracks = [pymap3d.geodetic2enu(s.cols["lat_deg"][:, j], s.cols["lon_deg"][:, j], home[2],
                                   *home)[:2] for j in range(len(s.ids))]
    east = np.concatenate([e for e, _ in tracks])
    north = np.concatenate([n for _, n in tracks])
    ok = np.isfinite(east) & np.isfinite(north)
    wide = max(float(np.ptp(east[ok])), 1.0) if ok.any() else 1.0
    tall = max(float(np.ptp(north[ok])), 1.0) if ok.any() else 1.0
    # the panel shaped like the flown area (equal aspect that fills it, within reason)
    fig, ax = plt.subplots(figsize=(10, min(max(10 * tall / wide, 3.0), 9.0)))
    for pts in paths_enu:
        ax.plot(pts[:, 0], pts[:, 1], color="0.7", lw=0.8)
    for j, i in enumerate(s.ids):
        e, n = tracks[j]
        ax.plot(e, n, lw=1, label=f"drone {i}")
        marks = np.arange(0, s.t_s.size, max(s.t_s.size // 6, 1))
        ax.plot(e[marks], n[marks], "k.", ms=3)
    ax.set(xlabel="east [m]", ylabel="north [m]", title="tracks (dots: equal time marks)")
    if ok.any():  # the tracks, not the paths' full drawn length
        pad = 0.05 * max(wide, tall)
        ax.set_xlim(east[ok].min() - pad, east[ok].max() + pad)
        ax.set_ylim(north[ok].min() - pad, north[ok].max() + pad)
    ax.set_aspect("equal", adjustable="box")  # the limits kept, the box shaped to them
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    out["tracks"] = _png(fig)
    plt.close(fig)
    panels = [("edge_error", "x̄_i − x̄_j [m]", [(m["edge_errors"][:, j], f"{a}-{b}", "-")
                                              for j, (a, b) in enumerate(edges)]),
              ("rates", "x̄̇ (solid), x̄̇_d (dashed) [m/s]",
               [(np.gradient(s.cols["x_bar_m"][:, j], s.t_s), f"x̄̇ {i}", "-")
                for j, i in enumerate(s.ids)]
               + [(s.cols["x_bar_dot_d_mps"][:, j], f"x̄̇_d {i}", "--")
                  for j, i in enumerate(s.ids)]),
              ("amplitude", "A_i [m]", [(s.cols["amplitude_m"][:, j], f"A {i}", "-")
                                        for j, i in enumerate(s.ids)]),
              ("speed", "ground speed [m/s] (dashed: nominal v)",
               [(s.cols["groundspeed_mps"][:, j], f"{i}", "-") for j, i in enumerate(s.ids)]
               + [(np.full(s.t_s.size, v_mps), "v", "--")])]
    for key, label, lines in panels:
        fig, ax = plt.subplots(figsize=(7, 2.8))
        for y, name, style in lines:
            ax.plot(s.t_s, y, style, lw=1, label=name)
        ax.set(xlabel="t [s]", ylabel=label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=4)
        out[key] = _png(fig)
        plt.close(fig)
    return out


STYLE = ("body{font:14px/1.45 system-ui,sans-serif;margin:0 auto;max-width:1100px;padding:0 "
         "2em 3em;color:#222}header{border-bottom:3px solid #1f77b4;margin-bottom:1em}"
         "header p{color:#666;margin:0 0 .6em}h1{margin:.6em 0 .1em}h2{border-bottom:1px "
         "solid #ddd;padding-bottom:.2em;margin-top:1.6em}table{border-collapse:collapse}"
         "th,td{border:1px solid #ddd;padding:4px 10px;text-align:left;vertical-align:top}"
         "#metrics th{background:#f4f6f8;width:22em}img{max-width:100%}figure{margin:1em 0}"
         "#events{columns:2;font-size:12px;color:#444}")


def html_report(title: str, m: dict, pngs: dict[str, bytes], events: list[dict]) -> str:
    """One self-contained page: metrics, alerts, figures, events (``events``: dicts with
    t_s [s from the first sample, None if unknown], kind, sysid, text)."""
    def fmt(v):
        return "-" if v is None else f"{v:.2f}" if isinstance(v, float) else html.escape(str(v))

    def per_drone(d: dict, unit: str = "") -> str:
        return ", ".join(f"{k}: {fmt(v)}{unit}" for k, v in d.items()) or "-"

    rows = [("time to converge (all gaps < 1 m for good)", fmt(m["converged_below_1m_at_s"])
             + " s"), ("residual after convergence, RMS", fmt(m["residual_rms_m"]) + " m"),
            ("residual after convergence, max", fmt(m["residual_max_m"]) + " m"),
            ("amplitude mean / max", f"{fmt(m['amplitude_mean_m'])} / "
             f"{fmt(m['amplitude_max_m'])} m"),
            ("time at the amplitude cap [s per drone]", per_drone(m["time_at_cap_s"])),
            ("link loss per drone (sequence gaps)", per_drone(m["loss_pct"], " %")),
            ("final gaps [m]", per_drone(m["final_gaps_m"])),
            ("alerts raised", str(sum(1 for e in events if e["kind"] == "alert"
                                      and e["text"].startswith("raised")))),
            ("duration", fmt(m["duration_s"]) + " s")]
    imgs = "".join(f'<figure><img alt="{k}" src="data:image/png;base64,'
                   f'{base64.b64encode(v).decode()}"></figure>' for k, v in pngs.items())
    spans = alert_spans(events)
    al = "".join(f"<tr><td>{fmt(a['raised_s'])}</td><td>{fmt(a['cleared_s'])}</td>"
                 f"<td>{fmt(a['sysid'])}</td><td>{html.escape(a['text'])}</td></tr>"
                 for a in spans) or "<tr><td colspan='4'>none</td></tr>"
    ev = "".join(f"<li>{fmt(e['t_s'])} s · {html.escape(e['kind'])}: {html.escape(e['text'])}"
                 "</li>" for e in events if e["kind"] != "alert") or "<li>none</li>"
    table = "".join(f"<tr><th>{html.escape(a)}</th><td>{b}</td></tr>" for a, b in rows)
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{STYLE}</style></head><body>"
            f"<header><h1>{html.escape(title)}</h1><p>formation-gcs flight report</p></header>"
            f"<h2>Results</h2><table id='metrics'>{table}</table>"
            "<h2>Alerts</h2><table id='alerts'><tr><th>raised [s]</th><th>cleared [s]</th>"
            f"<th>drone</th><th>alert</th></tr>{al}</table><h2>Figures</h2>{imgs}"
            f"<h2>Events</h2><ul id='events'>{ev}</ul></body></html>")


# -- sources ---------------------------------------------------------------------------------
def rows_from_session(db_path, session_id: int):
    """(rows, events, config or None) of a recorded session."""
    import json
    import sqlite3

    from formation.config import parse_config
    from gcs.records.store import require_session

    db = sqlite3.connect(db_path)
    try:
        require_session(db, db_path, session_id)
        raw = db.execute("SELECT t_unix_s, sysid, x_bar_m, amplitude_m, x_bar_dot_d_mps, "
                         "groundspeed_mps, lat_deg, lon_deg, loss_pct, time_boot_ms FROM status "
                         "WHERE "
                         "session_id = ? ORDER BY t_unix_s", (session_id,)).fetchall()
        stored = db.execute("SELECT t_unix_s, kind, sysid, text FROM events WHERE "
                            "session_id = ? ORDER BY t_unix_s", (session_id,)).fetchall()
        cfg_row = db.execute("SELECT config_json FROM revisions WHERE session_id = ? AND "
                             "outcome IN ('running', 'applied') ORDER BY t_unix_s DESC",
                             (session_id,)).fetchone()
    finally:
        db.close()
    t0 = raw[0][0] if raw else 0.0
    names = ("x_bar_m", "amplitude_m", "x_bar_dot_d_mps", "groundspeed_mps", "lat_deg",
             "lon_deg", "loss_pct", "time_boot_ms")
    events = [{"t_s": t - t0, "kind": k, "sysid": i, "text": x} for t, k, i, x in stored]
    rows = [{"t_s": r[0] - t0, "sysid": r[1], **dict(zip(names, r[2:], strict=True))}
            for r in raw]
    cfg = parse_config(json.loads(cfg_row[0]), "recorded config") if cfg_row else None
    return (*on_drone_clock(rows, events), cfg)


def rows_from_tlog(path, cfg, every_s: float = 0.5):
    """Replay a tlog (or several, merged) and sample every drone's reported status every
    ``every_s`` [s]; events are the station's own as the replay raises them."""
    from gcs.records.replay import Replay, replay_station

    station = replay_station(cfg)
    replay = Replay(station, path)
    events: list[dict] = []
    station.fleet.listeners.append(lambda kind, sysid, text: events.append(
        {"t_s": replay.now_s, "kind": kind, "sysid": sysid, "text": text}))
    rows, next_t = [], 0.0
    while replay.step():
        if replay.now_s < next_t:
            continue
        next_t = replay.now_s + every_s
        for v in station.vehicles.values():
            s = v.status
            route = None if v.lost else v.primary(replay.now_s)
            if s is None or route is None:
                continue
            tel = v.telemetry
            rows.append({"t_s": replay.now_s, "sysid": v.sysid, "x_bar_m": s.x_bar_m,
                         "amplitude_m": s.amplitude_m, "x_bar_dot_d_mps": s.x_bar_dot_d_mps,
                         "groundspeed_mps": tel.get("groundspeed_mps"),
                         "lat_deg": tel.get("lat_deg"), "lon_deg": tel.get("lon_deg"),
                         "loss_pct": route.link.stats.loss_pct(v.sysid),
                         "time_boot_ms": s.time_boot_ms})
    replay.require_frames()
    events += [{"t_s": replay.now_s, "kind": "tlog", "sysid": None, "text": f"damaged: {d}"}
               for d in replay.damage()]
    return on_drone_clock(rows, events)


def rows_from_simulation(c, cfg):
    """Columns of ``fgcs simulate``'s CSV (``sim.output.read_csv``) as report rows (positions
    back to geodetic). The caller reads the file: the station does not import the simulator."""
    import pymap3d

    home = (cfg.home.lat_deg, cfg.home.lon_deg, cfg.home.alt_m)
    lat, lon, _ = pymap3d.enu2geodetic(c["x_m"], c["y_m"], np.zeros(c["x_m"].size), *home)
    return [{"t_s": float(c["t_s"][k]), "sysid": int(c["drone"][k]), "x_bar_m": c["x_bar"][k],
             "amplitude_m": c["amplitude"][k], "x_bar_dot_d_mps": c["x_bar_dot_d"][k],
             "groundspeed_mps": None, "lat_deg": float(lat[k]), "lon_deg": float(lon[k]),
             "loss_pct": None}
            for k in range(c["t_s"].size)]


def write_report(rows, events, cfg, title: str, out_html, png_dir=None) -> dict:
    from pathlib import Path

    from gcs.core.geometry import path_points

    if not rows:
        raise ValueError("no formation status to report on")
    rows, events = from_session_start(rows, events)
    s = from_rows(rows)
    edges = [(a, b) for a, b in cfg.graph.edges if a in s.ids and b in s.ids]
    g = cfg.gains.gains()
    m = metrics(s, edges, g.amplitude_cap)
    home = (cfg.home.lat_deg, cfg.home.lon_deg, cfg.home.alt_m)
    pngs = figures(s, edges, g.v, [path_points(d.path.spec())[:, :2] for d in cfg.drones], home)
    Path(out_html).write_text(html_report(title, m, pngs, events))
    if png_dir is not None:
        Path(png_dir).mkdir(parents=True, exist_ok=True)
        for k, v in pngs.items():
            (Path(png_dir) / f"{k}.png").write_bytes(v)
    return m
