"""``fgcs``: the formation-gcs command line.

Subcommands: ``simulate`` (batch simulation of a config), ``reproduce`` (the paper's figures),
``schema`` (JSON Schema of the formation config). Exit codes: 0 success, 2 invalid input
(config, arguments), 1 anything else.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from sim.config import ConfigError, FormationConfig, load_config


def _simulate(args: argparse.Namespace) -> int:
    from sim.output import format_summary, write_csv
    from sim.simulator import Simulation

    cfg = load_config(args.config)
    if args.log_every < 1:
        raise ConfigError("--log-every", [("--log-every", "must be a whole number >= 1")])
    duration = args.duration if args.duration is not None else cfg.sim.duration_s
    if duration <= 0:
        raise ConfigError("--duration", [("--duration", "must be > 0 s")])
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
    from sim.figures import reproduce

    for path in reproduce(Path(args.out), seed=args.seed):
        print(f"wrote {path}")
    return 0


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

    c = sub.add_parser("schema", help="print the formation config's JSON Schema")
    c.add_argument("--output", help="write it to this file instead")
    c.set_defaults(func=_schema)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = lambda msg, *a, **k: print(f"warning: {msg}", file=sys.stderr)
            return args.func(args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
