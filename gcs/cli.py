"""``fgcs``: the formation-gcs command line.

Subcommands: ``simulate`` (batch simulation of a config), ``reproduce`` (the paper's figures),
``station`` (headless station: registry and relay), ``sim swarm`` (simulated MAVLink drones),
``schema`` (JSON Schema of the formation config), ``sweep`` (many batch flights,
``gcs.cli_sweep``). Exit codes: 0 success, 2 invalid input
(config, arguments), 1 anything else (a command of the ``station`` extra run from the light
install says which extra to install).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import socket
import sys
import warnings
from pathlib import Path

from formation.config import ConfigError, FormationConfig, load_config, relayable
from gcs.cli_errors import FIGURES, WEB, MissingExtraError, UsageError, needs_station
from gcs.cli_records import _export, _replay, _report, _sessions
from gcs.cli_sweep import add_sweep_parser
from gcs.records.store import StoreError, probe_store


def _simulate(args: argparse.Namespace) -> int:
    from sim.output import format_summary, write_csv
    from sim.simulator import Simulation

    cfg = load_config(args.config)
    if args.log_every < 1:
        raise UsageError("--log-every", [("--log-every", "must be a whole number >= 1")])
    duration = args.duration if args.duration is not None else cfg.sim.duration_s
    if duration <= 0:
        raise UsageError("--duration", [("--duration", "must be > 0 s")])
    sim = Simulation(cfg, args.seed)
    res = sim.run(duration, args.log_every)
    if args.output:
        rows = write_csv(res, args.output)
        print(f"wrote {rows} rows to {args.output}")
    if args.json:
        print(json.dumps(res.summary, indent=2))
    else:
        print(format_summary(cfg.name, sim.seed, res.summary))
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    needs_station("reproduce", FIGURES)
    from sim.figures import reproduce

    for path in reproduce(Path(args.out), seed=args.seed):
        print(f"wrote {path}")
    return 0


def _agent(args: argparse.Namespace) -> int:
    import asyncio

    from airborne.stock.serve import serve_agent
    from wire.urls import parse_link

    cfg = relayable(load_config(args.config), args.config, agent=True)
    for flag, url in (("--autopilot", args.autopilot), ("--station", args.station)):
        try:
            parse_link(url)
        except ValueError as exc:
            raise UsageError(flag, [(flag, str(exc))]) from None
    if args.sysid not in cfg.ids:
        raise UsageError("--sysid", [("--sysid", f"{args.sysid} is not a drone of {cfg.name} "
                                                  f"({cfg.ids})")])
    asyncio.run(serve_agent(cfg, args.sysid, args.autopilot, args.station, args.mapping,
                            args.duration, out=lambda s: print(s, flush=True)))
    return 0


def _station(args: argparse.Namespace) -> int:
    import asyncio

    from gcs.core.headless import serve
    from wire.urls import parse_link

    cfg = relayable(load_config(args.config), args.config)
    st = cfg.station
    links = [("--link", u) for u in args.link] or [
        (f"station.links[{k}]", u) for k, u in enumerate(st.links)]
    forwards = [("--forward", u) for u in args.forward] or [
        (f"station.forwards[{k}]", u) for k, u in enumerate(st.forwards)]
    problems = []
    for where, url in links + forwards:
        try:
            parse_link(url)
        except ValueError as exc:
            problems.append((where, str(exc)))
    relay_hz = st.relay_hz if args.relay_hz is None else args.relay_hz
    if not relay_hz > 0:
        problems.append(("--relay-hz", "must be > 0 Hz"))
    if problems:
        raise (UsageError if args.link else ConfigError)(
            args.config if not args.link else "--link", problems)
    record = None if args.record_dir in ("", "none") else Path(args.record_dir)
    db = (None if args.db == "none" else Path(args.db) if args.db
          else record / "sessions.sqlite" if record else None)
    try:
        asyncio.run(serve(cfg, [u for _, u in links], relay_hz, args.duration,
                          out=lambda s: print(s, flush=True), record_dir=record,
                          forwards=[u for _, u in forwards], db_path=db))
    except StoreError as exc:
        raise UsageError("--db", [("--db", str(exc))]) from None
    except OSError as exc:  # e.g. the port is taken, the serial device is missing
        raise UsageError("--link", [("--link", f"cannot open: {exc}")]) from None
    except ValueError as exc:
        raise UsageError("--link", [("--link", str(exc))]) from None
    return 0


def _swarm(args: argparse.Namespace) -> int:
    from sim.swarm import run_swarm
    from wire.urls import parse_drones, parse_link

    cfg = relayable(load_config(args.config), args.config)
    try:
        link = parse_link(args.gcs)
        only = parse_drones(args.drones) if args.drones else None
    except ValueError as exc:
        raise UsageError("arguments", [("", str(exc))]) from None
    if not args.speedup > 0:
        raise UsageError("--speedup", [("--speedup", "must be > 0")])
    duration = args.duration if args.duration is not None else cfg.sim.duration_s
    key = None
    if args.signing:
        from wire.codec import signing_key

        try:
            key = signing_key(Path(args.signing).read_text().strip())
        except (OSError, ValueError) as exc:
            raise UsageError("--signing", [("--signing", f"{args.signing}: {exc}")]) from None
    try:
        n = run_swarm(cfg, (link.host, link.port), duration, args.speedup, only, args.seed,
                      args.processes, key)
    except ValueError as exc:
        raise UsageError("--drones", [("--drones", str(exc))]) from None
    print(f"swarm done: {n} drones flew {duration:g} s of simulated time", flush=True)
    return 0


def _serve(args: argparse.Namespace, demo: bool = False) -> int:
    needs_station("demo" if demo else "serve", WEB)
    import uvicorn

    from gcs.server.app import create_app
    from gcs.server.settings import DEFAULT_CONFIG, Settings
    from wire.urls import parse_link

    config = Path(args.config) if getattr(args, "config", None) else DEFAULT_CONFIG
    # a bad config exits 2 here, before the server starts
    cfg = relayable(load_config(config), str(config))
    links = getattr(args, "link", None) or None
    if demo:
        links = ["udpin:127.0.0.1:0"]  # the demo swarm finds the port it gets
    for url in links or []:
        try:
            parse_link(url)
        except ValueError as exc:
            raise UsageError("--link", [("--link", str(exc))]) from None
    cfg_links = links if links is not None else cfg.station.links
    for where, url, kind in ([("--link", u, socket.SOCK_DGRAM) for u in cfg_links]
                             + [("--port", f"tcp:{args.host}:{args.port}", socket.SOCK_STREAM)]):
        _must_bind(where, url, kind)  # before the URL is printed: one line, not a traceback
    if not demo and args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"warning: serving on {args.host}: reachable beyond this machine", file=sys.stderr)
    record = None if args.record_dir in ("", "none") else Path(args.record_dir)
    if record is not None:  # before the server starts: a clear message, not a traceback
        try:
            probe_store(record / "sessions.sqlite")
        except StoreError as exc:
            raise UsageError("--record-dir", [("--record-dir", str(exc))]) from None
    kw = {"token": args.token} if args.token else {}
    if args.basemap:
        kw["basemap"] = Path(args.basemap)
    try:  # before the server starts: the file named and what is wrong with it
        from gcs.server.app import basemap_path

        basemap_path(Settings(config_path=config, **kw), cfg)
    except ValueError as exc:
        where = "--basemap" if args.basemap else "station.basemap"
        raise UsageError(where, [(where, str(exc))]) from None
    sweep_dir = getattr(args, "sweep_dir", "sweeps")
    settings = Settings(config_path=config, links=links, host=args.host, port=args.port,
                        record_dir=record, demo_swarm=demo,
                        sweep_dir=None if sweep_dir in ("", "none") else Path(sweep_dir),
                        status_lines=not args.quiet,
                        demo_speedup=getattr(args, "speedup", 1.0), **kw)
    print(f"dashboard: http://{args.host}:{args.port}/?token={settings.token}", flush=True)
    print(f"token: {settings.token}", flush=True)
    uvicorn.run(create_app(settings), host=args.host, port=args.port, workers=1,
                log_level="warning", ws_max_size=1 << 20)
    return 0


def _must_bind(where: str, url: str, kind: int) -> None:
    """``ConfigError`` naming the option if the address a listener would take is in use."""
    from wire.urls import parse_link

    u = parse_link(url)
    if (kind == socket.SOCK_DGRAM and u.scheme != "udpin") or u.port == 0:
        return  # nothing this station listens on
    with socket.socket(socket.AF_INET, kind) as s:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
        try:
            s.bind((u.host, u.port))
        except OSError as exc:
            hint = ("--port PORT" if where == "--port"
                    else f"--link udpin:{u.host}:PORT (0 lets the system choose)")
            raise UsageError(where, [(where, f"{u.host}:{u.port} cannot be opened "
                                              f"({exc.strerror}): choose another, {hint}")]) \
                from None


def _schema(args: argparse.Namespace) -> int:
    text = json.dumps(FormationConfig.model_json_schema(), indent=2)
    if args.output:
        Path(args.output).write_text(text + "\n")
        print(f"wrote {args.output}")
    else:
        print(text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fgcs", description="formation-gcs: formation flight of "
                                "fixed-wing drones without speed control")
    p.add_argument("--log-level", default="warning",
                   choices=("debug", "info", "warning", "error"),
                   help="events and errors logged to stderr at this level and above "
                   "(default warning; the status lines on stdout are unaffected)")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="simulate a formation config (batch, headless)")
    s.add_argument("config", help="formation config (.yaml, .yml or .json)")
    s.add_argument("--duration", type=float, help="simulated seconds (default: the config's)")
    s.add_argument("--seed", type=int, help="random seed (default: the config's)")
    s.add_argument("--output", help="write the per-drone CSV here")
    s.add_argument("--log-every", type=int, default=10, help="log every K steps (default 10)")
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    s.set_defaults(func=_simulate)

    r = sub.add_parser("reproduce", help="write PNG figures reproducing the paper")
    r.add_argument("--out", default="figures", help="output folder (default: figures)")
    r.add_argument("--seed", type=int, default=0, help="seed of the simulated scenarios")
    r.set_defaults(func=_reproduce)

    st = sub.add_parser("station", help="run the station headless: registry and relay")
    st.add_argument("--config", required=True, help="formation config")
    st.add_argument("--link", action="append", default=[], metavar="URL",
                    help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or "
                    "serial:DEVICE:BAUD, options after ?, repeatable "
                    "(default: the config's station.links, udpin:127.0.0.1:14550)")
    st.add_argument("--forward", action="append", default=[], metavar="URL",
                    help="copy every vehicle frame to this output (e.g. udpout:127.0.0.1:14551"
                    " for QGroundControl), repeatable")
    st.add_argument("--relay-hz", type=float, help="relay rate in the drones' clock "
                    "(default: the config's station.relay_hz, 5)")
    st.add_argument("--duration", type=float, help="stop after this many wall seconds")
    st.add_argument("--record-dir", default="records",
                    help="tlog folder, one file per link per run (default: records; none: off)")
    st.add_argument("--db", help="session database (SQLite; default RECORD_DIR/sessions.sqlite,"
                    " none: off)")
    st.set_defaults(func=_station)

    ag = sub.add_parser("agent", help="the formation agent for a stock autopilot (ArduPlane, "
                        "PX4) in GUIDED: between the autopilot and the station")
    ag.add_argument("--config", required=True, help="formation config")
    ag.add_argument("--autopilot", required=True, metavar="URL", help="the autopilot: "
                    "udpin:127.0.0.1:14600 (SITL --out), tcp:127.0.0.1:5760, serial:DEV:BAUD")
    ag.add_argument("--station", required=True, metavar="URL",
                    help="the station, e.g. udpout:127.0.0.1:14550")
    ag.add_argument("--sysid", type=int, required=True, help="the drone's id (= its sysid)")
    ag.add_argument("--mapping", choices=("attitude", "heading", "heading_field"),
                    help="command mapping (default: the config's stock.mapping)")
    ag.add_argument("--duration", type=float, help="stop after this many wall seconds")
    ag.set_defaults(func=_agent)

    simp = sub.add_parser("sim", help="simulated drones")
    simsub = simp.add_subparsers(dest="sim_command", required=True)
    sw = simsub.add_parser("swarm", help="fly a config's drones as MAVLink vehicles over UDP")
    sw.add_argument("config", help="formation config")
    sw.add_argument("--gcs", default="udp:127.0.0.1:14550", help="station udp:HOST:PORT")
    sw.add_argument("--speedup", type=float, default=1.0, help="simulated time x wall time")
    sw.add_argument("--drones", help="subset of sysids, e.g. 1-4,7")
    sw.add_argument("--processes", type=int, default=1, help="spread drones over P processes")
    sw.add_argument("--duration", type=float, help="simulated seconds (default: the config's)")
    sw.add_argument("--seed", type=int, help="initial-pose seed (default: the config's)")
    sw.add_argument("--signing", metavar="FILE",
                    help="sign the drones' links with the passphrase or hex key in FILE")
    sw.set_defaults(func=_swarm)

    sv = sub.add_parser("serve", help="the station with its web dashboard (FastAPI)")
    sv.add_argument("--config", help="formation config (default: configs/default_8.yaml)")
    sv.add_argument("--link", action="append", default=[], metavar="URL",
                    help="as for `fgcs station` (default: the config's station.links)")
    sv.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    sv.add_argument("--port", type=int, default=8000)
    sv.add_argument("--token", help="write token (default: FGCS_TOKEN, else generated)")
    sv.add_argument("--record-dir", default="records", help="tlog folder (none: off)")
    sv.add_argument("--sweep-dir", default="sweeps", help="where the Sessions card finds "
                    "fgcs sweep's results folders (none: off)")
    sv.add_argument("--quiet", action="store_true", help="no status line a second")
    sv.set_defaults(func=_serve)

    dm = sub.add_parser("demo", help="the dashboard plus a simulated swarm on loopback")
    dm.add_argument("--config", help="formation config (default: configs/default_8.yaml)")
    dm.add_argument("--host", default="127.0.0.1")
    dm.add_argument("--port", type=int, default=8000)
    dm.add_argument("--speedup", type=float, default=1.0, help="swarm time x wall time")
    dm.add_argument("--token", help="write token (default: FGCS_TOKEN, else generated)")
    dm.add_argument("--record-dir", default="none", help="tlog folder (default: none)")
    dm.add_argument("--sweep-dir", default="sweeps", help="fgcs sweep's results folders, "
                    "listed in the Sessions card (none: off)")
    dm.add_argument("--quiet", action="store_true", help="no status line a second")
    dm.set_defaults(func=lambda a: _serve(a, demo=True))
    for web in (sv, dm):
        web.add_argument("--basemap", metavar="FILE.pmtiles", help="a raster PMTiles file "
                         "drawn under the map card, served offline (default: the config's "
                         "station.basemap, else a metric grid)")

    rp = sub.add_parser("replay", help="replay a tlog through the station's pipeline (sends "
                        "nothing)")
    rp.add_argument("tlog", help="a tlog (ours, QGroundControl's, MAVProxy's, mavlogdump's)")
    rp.add_argument("--speed", type=float, help="x real time (default: as fast as possible)")
    rp.add_argument("--config", help="formation config (default: configs/default_8.yaml)")
    rp.add_argument("--serve", action="store_true", help="show it on the dashboard (pause, "
                    "seek, speed 1-50x) at http://127.0.0.1:PORT instead")
    rp.add_argument("--port", type=int, default=8000, help="dashboard port with --serve")
    rp.add_argument("--token", help="write token with --serve (default: FGCS_TOKEN, else "
                    "generated)")
    rp.set_defaults(func=_replay)

    ex = sub.add_parser("export", help="a recorded session's 2 Hz formation status")
    ex.add_argument("session", type=int, metavar="SESSION_ID")
    ex.add_argument("--format", choices=["csv", "parquet"], default="csv")
    ex.add_argument("--db", default="records/sessions.sqlite", help="session database")
    ex.add_argument("--out", help="output file (default: session_ID.FORMAT)")
    ex.set_defaults(func=_export)

    rep = sub.add_parser("report", help="flight report (HTML, PNGs) of a session or a tlog")
    rep.add_argument("source", metavar="SESSION_ID|FILE.tlog")
    rep.add_argument("--out", default="report.html")
    rep.add_argument("--png", help="also write the panels as PNGs into this folder")
    rep.add_argument("--db", default="records/sessions.sqlite", help="session database")
    rep.add_argument("--config", help="formation config (default: the session's, else "
                     "configs/default_8.yaml)")
    rep.set_defaults(func=_report)

    ss = sub.add_parser("sessions", help="list the recorded sessions")
    ss.add_argument("--db", default="records/sessions.sqlite", help="session database")
    ss.set_defaults(func=_sessions)

    add_sweep_parser(sub)

    c = sub.add_parser("schema", help="print the formation config's JSON Schema")
    c.add_argument("--output", help="write it to this file instead")
    c.set_defaults(func=_schema)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = lambda msg, *a, **k: print(f"warning: {msg}", file=sys.stderr)
            return args.func(args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except MissingExtraError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C in a command that does not take it itself: no traceback
        print("\nstopped by Ctrl-C", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (fgcs schema | head): no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
