"""The flight-record commands of ``fgcs``: replay, export, sessions, report."""

from __future__ import annotations

import argparse
import sqlite3
from pathlib import Path

from formation.config import load_config
from gcs.cli_errors import UsageError
from gcs.records.store import StoreError, check_store, unusable


def _replay(args: argparse.Namespace) -> int:
    from gcs.records.replay import Replay, replay_station
    from gcs.server.settings import DEFAULT_CONFIG

    cfg = load_config(args.config or DEFAULT_CONFIG)
    if not Path(args.tlog).is_file():
        raise UsageError(args.tlog, [("", "no such tlog file")])
    if args.serve:
        return _serve_replay(args)
    if args.speed is not None and not 0 < args.speed <= 1000:
        raise UsageError("--speed", [("--speed", "must be in (0, 1000]")])
    station = replay_station(cfg)
    replay = Replay(station, args.tlog)
    end = replay.run(args.speed, out=lambda s: print(s, flush=True) if args.speed else None)
    vs = sorted(station.vehicles)
    gap = station.max_gap_m()
    try:
        replay.require_frames()
    except ValueError as exc:
        raise UsageError(args.tlog, [("", str(exc))]) from None
    print(f"replayed {replay.valid_frames} of {end.frames} frames, {replay.now_s:.1f} s of "
          f"{args.tlog}: vehicles {vs}, state {station.monitor.state}, max gap "
          f"{'-' if gap is None else f'{gap:.2f} m'}", flush=True)
    for d in replay.damage():
        print(f"damaged: {d}" + (" (everything before it replayed)" if d.startswith("stopped")
                                 else ""), flush=True)
    return 0


def _serve_replay(args: argparse.Namespace) -> int:
    """The dashboard on a replay: no live link at all, nothing recorded, nothing sent."""
    from gcs.cli_errors import WEB, needs_station

    needs_station("replay --serve", WEB)
    import uvicorn

    from gcs.server.app import create_app
    from gcs.server.replayer import SPEEDS
    from gcs.server.settings import DEFAULT_CONFIG, Settings

    if args.speed is not None and not SPEEDS[0] <= args.speed <= SPEEDS[1]:
        raise UsageError("--speed", [("--speed", f"must be in {SPEEDS[0]:g}..{SPEEDS[1]:g} "
                                       "with --serve")])
    kw = {"token": args.token} if args.token else {}
    settings = Settings(config_path=Path(args.config) if args.config else DEFAULT_CONFIG,
                        links=[], forwards=[], port=args.port, record_dir=None,
                        replay=[Path(args.tlog)], replay_speed=args.speed or 1.0, **kw)
    print(f"dashboard: http://127.0.0.1:{args.port}/?token={settings.token}", flush=True)
    uvicorn.run(create_app(settings), host="127.0.0.1", port=args.port, workers=1,
                log_level="warning", ws_max_size=1 << 20)
    return 0


def _export(args: argparse.Namespace) -> int:
    from gcs.records.store import export_status

    db = Path(args.db)
    if not db.is_file():
        raise UsageError("--db", [("--db", f"{db}: no such session database")])
    out = args.out or f"session_{args.session}.{args.format}"
    try:
        n = export_status(db, args.session, out, args.format)
    except KeyError as exc:
        raise UsageError("SESSION_ID", [("", str(exc.args[0]))]) from None
    except sqlite3.DatabaseError as exc:
        raise UsageError("--db", [("--db", str(unusable(db, exc)))]) from None
    except RuntimeError as exc:
        raise UsageError("--format", [("--format", str(exc))]) from None
    print(f"wrote {n} rows to {out}")
    return 0


def _sessions(args: argparse.Namespace) -> int:
    from datetime import UTC, datetime

    from gcs.records.store import sessions

    if not Path(args.db).is_file():
        raise UsageError("--db", [("--db", f"{args.db}: no such session database")])
    try:
        check_store(args.db)
        found = sessions(args.db)
    except StoreError as exc:
        raise UsageError("--db", [("--db", str(exc))]) from None
    except sqlite3.DatabaseError as exc:
        raise UsageError("--db", [("--db", str(unusable(args.db, exc)))]) from None
    for s in found:
        start = datetime.fromtimestamp(s["started_unix_s"], UTC).strftime("%Y-%m-%d %H:%M:%S")
        end = "open" if s["ended_unix_s"] is None else (
            f"{s['ended_unix_s'] - s['started_unix_s']:.0f} s, "
            + ("clean" if s["clean"] else "ended uncleanly"))
        print(f"{s['id']:4d}  {start} UTC  {s['config']:<16} {s['status_rows']:7d} rows  {end}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from gcs.cli_errors import FIGURES, needs_station

    needs_station("report", FIGURES)
    from gcs.records import report
    from gcs.server.settings import DEFAULT_CONFIG

    cfg = load_config(args.config) if args.config else None
    src = args.source
    try:
        if src.isdigit():
            if not Path(args.db).is_file():
                raise UsageError("--db", [("--db", f"{args.db}: no such session database")])
            rows, events, recorded = report.rows_from_session(args.db, int(src))
            cfg = cfg or recorded or load_config(DEFAULT_CONFIG)
            title = f"session {src}: {cfg.name}"
        elif Path(src).is_file():
            cfg = cfg or load_config(DEFAULT_CONFIG)
            rows, events = report.rows_from_tlog(src, cfg)
            title = f"{Path(src).name}: {cfg.name}"
        else:
            raise UsageError(src, [("", "neither a session id nor a tlog file")])
        m = report.write_report(rows, events, cfg, title, args.out, args.png)
    except (KeyError, ValueError) as exc:
        raise UsageError(src, [("", str(exc.args[0]))]) from None
    except sqlite3.DatabaseError as exc:
        raise UsageError("--db", [("--db", str(unusable(args.db, exc)))]) from None
    conv = m["converged_below_1m_at_s"]
    rms = m["residual_rms_m"]  # after convergence: none for a flight that never converged
    rms_txt = "- (never converged)" if conv is None or rms is None else f"{rms:.2f} m"
    print(f"wrote {args.out}: converged at {'-' if conv is None else f'{conv:.1f} s'}, "
          f"residual RMS {rms_txt}")
    return 0
