"""Replay speed: how many tlog frames per second the station pipeline takes, hence the
fastest a recorded flight can be replayed (and how long a seek back costs).

Run: ``make bench`` (or ``python benchmarks/replay_speed.py [--quick]``). Flies default_8
(8 drones) through a recording station on loopback, then replays its tlog as fast as
possible (``Replay.run(None)``, the pipeline of a live link: decode, registry, ground
monitor, gap history, alerts) and prints a Markdown table for the README.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from formation.config import load_config  # noqa: E402
from gcs.records.replay import Replay, replay_station, tlog_span_s  # noqa: E402
from tests.gcs.flights import fly  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    cfg = load_config(ROOT / "configs" / "default_8.yaml")
    drone_s, speedup = (30.0, 5.0) if args.quick else (120.0, 4.0)
    with tempfile.TemporaryDirectory() as tmp:
        station, _ = asyncio.run(fly(cfg, drone_s, speedup, record_dir=Path(tmp)))
        tlog = station.links[0].tlog.path
        first, last = tlog_span_s([tlog])
        rows = []
        for _ in range(3):
            st = replay_station(cfg)
            rp = Replay(st, tlog)
            t0 = time.perf_counter()
            rp.run(None)
            rows.append((rp.frames, time.perf_counter() - t0))
        frames, wall = min(rows, key=lambda r: r[1])
        span = last - first
        per_flight_s = frames / drone_s  # what a real (1x) flight of 8 drones writes
        print("| tlog | frames | recorded over [s] | replay wall [s] | frames/s | "
              "× real time of an 8-drone flight |")
        print("|---|---:|---:|---:|---:|---:|")
        print(f"| default_8, {drone_s:g} s of flight (flown at {speedup:g}×) | {frames} | "
              f"{span:.1f} | {wall:.2f} | {frames / wall:,.0f} | "
              f"{frames / wall / per_flight_s:.0f} |")


if __name__ == "__main__":
    main()
