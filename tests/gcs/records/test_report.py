"""Flight reports: metrics that agree with `fgcs simulate`, and reports of a recorded session
and of its tlog."""

import asyncio
import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from formation.config import load_config
from gcs.records import report
from sim.output import read_csv
from tests import FGCS, ROOT
from tests.gcs.flights import MAX_LAG_WALL_S, fly

DELTA = ROOT / "configs" / "delta_3.yaml"


def test_report_metrics_agree_with_the_simulators_summary(tmp_path):
    csv = tmp_path / "run.csv"
    r = subprocess.run([FGCS, "simulate", str(DELTA), "--duration", "60", "--output", str(csv),
                        "--log-every", "50", "--json"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout[r.stdout.index("{"):])  # after "wrote N rows to ..."
    cfg = load_config(DELTA)
    rows = report.rows_from_simulation(read_csv(csv), cfg)
    m = report.metrics(report.from_rows(rows), [tuple(e) for e in cfg.graph.edges],
                       cfg.gains.gains().amplitude_cap)
    assert summary["converged_below_1m_at_s"] is not None
    assert m["converged_below_1m_at_s"] == pytest.approx(summary["converged_below_1m_at_s"])
    for edge, gap in summary["final_gaps_m"].items():
        assert m["final_gaps_m"][edge] == pytest.approx(gap, abs=1e-6)
    assert m["residual_max_m"] < 1.0 and 0 < m["amplitude_max_m"] <= cfg.gains.gains().amplitude_cap


def test_reports_of_a_recorded_session_and_of_its_tlog(tmp_path):
    cfg = load_config(DELTA)

    station, _ = asyncio.run(fly(cfg, 40.0, 5.0, record_dir=tmp_path,
                                 db_path=tmp_path / "sessions.sqlite"))
    sid, tlog = station.recorder.session_id, station.links[0].tlog.path
    for source, out in ((str(sid), tmp_path / "session.html"), (str(tlog), tmp_path / "t.html")):
        r = subprocess.run([FGCS, "report", source, "--db", str(tmp_path / "sessions.sqlite"),
                            "--config", str(DELTA), "--out", str(out), "--png",
                            str(tmp_path / f"png_{out.stem}")], capture_output=True, text=True,
                           timeout=180)
        assert r.returncode == 0, r.stderr
        assert "converged at" in r.stdout
        page = out.read_text()
        assert "time to converge" in page and page.count("data:image/png;base64,") == 5
        # self-contained: no external asset. The embedded PNGs are left out of the search:
        # "http" is four base64 letters, and a figure's data held them once in a clean run
        text = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page)
        assert "http" not in text.replace("charset", "")
        assert len(list((tmp_path / f"png_{out.stem}").glob("*.png"))) == 5
    r = subprocess.run([FGCS, "report", "99", "--db", str(tmp_path / "sessions.sqlite")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no session 99" in r.stderr


def doctored_tlog(src: Path, out: Path, drop_every: int, drop_sysid: int, silent_sysid: int,
                  silent_s: tuple[float, float]) -> float:
    """A copy of ``src`` with every ``drop_every``-th frame of one drone removed (sequence
    gaps: link loss) and another drone silent for a while (lost, then back). Returns the
    silence in that drone's own clock [s] (its last time_boot_ms before the cut to its first
    after): a loaded machine flies slower than the speedup, so the tlog's wall seconds do
    not say how much flight they held."""
    from gcs.records.replay import read_tlog
    from wire.formation_dialect import MAVLink

    mav = MAVLink(None)
    t0, n, kept = None, 0, bytearray()
    before_ms = after_ms = None
    for us, frame in read_tlog(src):
        t0 = us if t0 is None else t0
        sysid = frame[5] if frame[0] == 0xFD else frame[3]
        if sysid == drop_sysid:
            n += 1
            if n % drop_every == 0:
                continue
        wall_s = (us - t0) / 1e6
        if sysid == silent_sysid:
            if silent_s[0] <= wall_s < silent_s[1]:
                continue
            boot_ms = getattr(mav.parse_char(frame), "time_boot_ms", None)
            if boot_ms is not None and wall_s < silent_s[0]:
                before_ms = boot_ms
            elif boot_ms is not None and after_ms is None:
                after_ms = boot_ms
        kept += us.to_bytes(8, "big") + frame
    out.write_bytes(bytes(kept))
    return (after_ms - before_ms) / 1e3


def test_the_report_gives_link_loss_per_drone_and_alerts_with_their_times(tmp_path):
    cfg = load_config(DELTA)
    station, _ = asyncio.run(fly(cfg, 40.0, 5.0, record_dir=tmp_path,
                                 db_path=tmp_path / "sessions.sqlite"))
    # live, on loopback: every drone's loss is recorded, and it is ~0
    rows, events, _ = report.rows_from_session(tmp_path / "sessions.sqlite",
                                               station.recorder.session_id)
    s = report.from_rows(rows)
    m = report.metrics(s, [tuple(e) for e in cfg.graph.edges], 10.0)
    # on the drones' clock: 40 s of flight at 5x (8 s of wall), x̄ advancing at about v
    assert 30.0 < m["duration_s"] <= 40.0  # recorded from the first status to the stop
    rate = np.nanmedian(np.gradient(s.cols["x_bar_m"], s.t_s, axis=0))
    assert rate == pytest.approx(cfg.gains.v_mps, rel=0.2)  # read as 5 v on the wall clock
    assert set(m["loss_pct"]) == {"1", "2", "3"} and all(v < 1.0 for v in m["loss_pct"].values())

    bad = tmp_path / "doctored.tlog"
    # 2 s of the tlog's wall clock: 10 s of flight at 5x, less on a loaded machine, or up to
    # MAX_LAG_WALL_S x 5 more where the swarm was catching up a lag (it runs the missed ticks
    # back to back: 11.21 s was cut once beside `stress-ng --cpu 2`), each end +- a frame
    silent_s = doctored_tlog(station.links[0].tlog.path, bad, 5, 2, 3, (3.0, 5.0))
    assert 2.0 * 5.0 * 0.5 < silent_s < (2.0 + MAX_LAG_WALL_S) * 5.0 + 0.5
    rows, events = report.rows_from_tlog(bad, cfg)
    m = report.metrics(report.from_rows(rows), [tuple(e) for e in cfg.graph.edges], 10.0)
    assert m["loss_pct"]["2"] == pytest.approx(20.0, abs=1.0)
    assert m["loss_pct"]["1"] < 0.5
    spans = report.alert_spans(events)
    lost = [a for a in spans if a["text"].startswith("drone 3 lost")]
    assert len(lost) == 1 and lost[0]["sysid"] == 3
    # in flight seconds (the report's clock is the drones'): silent for ``silent_s`` of its
    # flight, lost 3 s of flight after its last frame, back at the end (on the wall clock this
    # read 1.4 s); the 2 Hz sampling of the tlog adds up to 2.5 s. Taken as 10 s, this failed
    # with a second test process on the cores: 3.2 s held, the flight slower than 5x
    held = lost[0]["cleared_s"] - lost[0]["raised_s"]
    assert silent_s - 3.0 - 2.5 < held < silent_s - 3.0 + 2.5, (lost[0], silent_s)
    assert 0.0 < lost[0]["raised_s"] < m["duration_s"]
    out = tmp_path / "r.html"
    report.write_report(rows, events, cfg, "doctored", out)
    page = out.read_text()
    assert "link loss per drone" in page
    assert f"2: {m['loss_pct']['2']:.2f} %" in page
    assert "drone 3 lost" in page[page.index("id='alerts'"):page.index("<figure>")]


def test_the_report_counts_from_the_session_start_and_fits_its_tracks(tmp_path):
    """An alert raised before the first status sample (a link down at start) read -2.0 s; the
    tracks panel was a thin strip in a 7 x 5 box. Now every time is from the session's start
    and the panel takes the flown area's shape."""
    from sim.simulator import Simulation

    cfg = load_config(DELTA)
    res = Simulation(cfg, 0).run(40.0, log_every=50)
    csv = tmp_path / "run.csv"
    from sim.output import write_csv

    write_csv(res, csv)
    rows = report.rows_from_simulation(read_csv(csv), cfg)
    events = [{"t_s": -2.0, "kind": "alert", "sysid": None,
               "text": "raised: link udpin:127.0.0.1:1 down: refused"},
              {"t_s": 5.0, "kind": "alert", "sysid": None,
               "text": "cleared: link udpin:127.0.0.1:1 down: refused"}]
    out = tmp_path / "r.html"
    report.write_report(rows, events, cfg, "start", out, png_dir=tmp_path / "png")
    page = out.read_text()
    alerts = page[page.index("id='alerts'"):page.index("<h2>Figures</h2>")]
    assert "<td>0.00</td><td>7.00</td>" in alerts  # raised at the start, held 7 s
    assert page.index("id='metrics'") < page.index("id='alerts'") < page.index("<figure>")
    from matplotlib.image import imread

    h, w = imread(tmp_path / "png" / "tracks.png").shape[:2]
    assert 0.25 < h / w < 0.9, (h, w)  # not the fixed 7 x 5 box whatever was flown
