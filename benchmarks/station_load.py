"""Station load: N simulated drones at 10 Hz telemetry each, in a process of their own.

Run: ``python benchmarks/station_load.py [--drones 100 250] [--seconds 20]``. For each N it
starts ``fgcs station`` as a subprocess on a free loopback port, flies N drones (guidance at
10 Hz, the standard telemetry mix: GLOBAL_POSITION_INT, ATTITUDE, FORMATION_STATUS at 10 Hz,
VFR_HUD 4 Hz, HEARTBEAT and SYS_STATUS 1 Hz) on parallel lines over a random spanning tree,
and measures over the window after a warm-up:

- station CPU % of one core (``/proc/PID/stat`` utime + stime over wall time);
- relay latency: FORMATION_NEIGHBOR's ``sent_time_us`` (the station's reckoning of the target
  drone's clock as the relay builds it) to its arrival at the drone's socket, in that clock,
  p50 and p99. Here a drone's clock is its process's monotonic clock, to which its
  FORMATION_STATUS stamps are set as they leave (so the station reckons it to the loopback's
  least latency); the stamps' whole milliseconds add +-0.5 ms to each figure;
- lost messages: sequence gaps in what the drones receive from the station, and the station's
  own loss figure for what it receives (its status line).

Latency is measured at *probe* drones (every 25th) flown by this process, lightly loaded,
while a second process flies the rest: a drone process that saturates its core would add its
own queueing to the figure (shown too, as "p99 at the loaded drones").
Prints a Markdown table for the README.
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing as mp
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from formation.config import parse_config
from sim.swarm import build_drones
from sim.vehicle import AUTOPILOT_COMPID
from wire.codec import Codec
from wire.linkstats import SeqTracker
from wire.messages import AGENT_COMPID

ROOT = Path(__file__).resolve().parent.parent
FGCS = str(Path(sys.executable).with_name("fgcs"))
CHUNK = 10  # drones stepped between yields


def config(n: int) -> dict:
    rng = np.random.default_rng(0)
    return {
        "name": f"load_{n}",
        "drones": [{"id": i + 1, "path": {"type": "line", "origin_m": [0.0, 25.0 * i]}}
                   for i in range(n)],
        "graph": {"edges": [[int(rng.integers(0, i)) + 1, i + 1] for i in range(1, n)]},
        "gains": {"v_mps": 8.0, "consensus": {"law": "rearmost", "slope_mps_per_m": 0.12,
                                              "window_periods": 0.5}},
        "sim": {"dt_s": 0.1, "omega_limit_radps": 0.785},
    }


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Radio(asyncio.DatagramProtocol):
    def __init__(self, drone, bench) -> None:
        self.drone, self.bench = drone, bench
        self.rx = Codec(drone.sysid, AUTOPILOT_COMPID)
        self.tx = {c: Codec(drone.sysid, c) for c in (AUTOPILOT_COMPID, AGENT_COMPID)}
        self.seq = SeqTracker()
        self.transport = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        now_us = self.bench.clock_s() * 1e6
        for msg in self.rx.decode(data, datagram=True):
            self.seq.add(msg.get_seq())
            if (msg.get_type() == "FORMATION_NEIGHBOR" and self.bench.measuring
                    and msg.sent_time_us > 0):
                self.bench.latency_us.append(now_us - msg.sent_time_us)
            self.send(self.drone.handle(msg, self.bench.t_s))

    def send(self, items) -> None:
        for comp, msg in items:
            if msg.get_type() == "FORMATION_STATUS":  # stamped as it leaves: the drone's clock
                msg.time_boot_ms = round(self.bench.clock_s() * 1000)
            self.transport.sendto(self.tx[comp].encode(msg))


class Bench:
    measuring = False
    t_s = 0.0

    def __init__(self) -> None:
        self.latency_us: list[float] = []
        self.start_s = time.monotonic()

    def clock_s(self) -> float:
        """The drones' clock [s]: this process's monotonic clock since it started."""
        return time.monotonic() - self.start_s


async def fly(cfg, port: int, seconds: float, warmup_s: float, station_pid: int,
              only: set[int]) -> dict:
    bench = Bench()
    drones = build_drones(cfg, 0, only)
    loop = asyncio.get_running_loop()
    radios = []
    for d in drones:
        _, r = await loop.create_datagram_endpoint(lambda d=d: Radio(d, bench),
                                                   local_addr=("127.0.0.1", 0),
                                                   remote_addr=("127.0.0.1", port))
        radios.append(r)
    dt = cfg.sim.dt_s
    start = time.monotonic()
    k, marks = 0, {}
    while bench.t_s < warmup_s + seconds:
        bench.t_s = k * dt
        if bench.t_s >= warmup_s and not bench.measuring:
            bench.measuring = True
            marks = {"wall": time.monotonic(), "cpu": cpu_s(station_pid),
                     "own": time.process_time()}
            for r in radios:
                r.seq = SeqTracker()
        for c in range(0, len(drones), CHUNK):
            for d, r in zip(drones[c:c + CHUNK], radios[c:c + CHUNK], strict=True):
                d.step(bench.t_s, dt)
                r.send(d.due(bench.t_s))
            await asyncio.sleep(0)
        k += 1
        await asyncio.sleep(max(start + k * dt - time.monotonic(), 0.0))
    wall = time.monotonic() - marks["wall"]
    out = {
        "cpu_pct": 100 * (cpu_s(station_pid) - marks["cpu"]) / wall,
        "own_cpu_pct": 100 * (time.process_time() - marks["own"]) / wall,
        "lat": np.array(bench.latency_us) / 1000.0,
        "lost_down": sum(r.seq.lost for r in radios),
        "got_down": sum(r.seq.received for r in radios),
        "sent_up": sum(sum(c.stats.frames_out for c in r.tx.values()) for r in radios),
    }
    for r in radios:
        r.transport.close()
    return out


def _load(cfg, port, seconds, warmup_s, pid, only, results) -> None:
    results.put(asyncio.run(fly(cfg, port, seconds, warmup_s, pid, only)))


def run(n: int, seconds: float, warmup_s: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"load_{n}.yaml"
        path.write_text(yaml.safe_dump(config(n)))
        cfg = parse_config(config(n))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        # its log to a file: alerts at 100 drones fill a pipe read only at the end, and a
        # station blocked writing its log stops serving (its status lines are few: piped)
        log = (Path(tmp) / "station.log").open("w+")
        station = subprocess.Popen([FGCS, "station", "--config", str(path), "--link",
                                    f"udpin:127.0.0.1:{port}", "--record-dir", "none"],
                                   cwd=ROOT, stdout=subprocess.PIPE, stderr=log, text=True)
        try:
            time.sleep(1.5)
            probes = set(range(1, n + 1, 25))
            ctx = mp.get_context("spawn")
            results = ctx.Queue()
            load = ctx.Process(target=_load, args=(cfg, port, seconds, warmup_s, station.pid,
                                                   set(range(1, n + 1)) - probes, results))
            load.start()
            out = asyncio.run(fly(cfg, port, seconds, warmup_s, station.pid, probes))
            bulk = results.get(timeout=seconds + warmup_s + 60)
            load.join()
            out["own_cpu_pct"] = bulk["own_cpu_pct"]
            out["bulk_lat"] = bulk["lat"]
            for key in ("lost_down", "got_down", "sent_up"):
                out[key] += bulk[key]
        finally:
            station.terminate()
            text, _ = station.communicate(timeout=30)
            log.seek(0)
            err = log.read()
            log.close()
        lines = [ln for ln in text.splitlines() if ln.startswith("t ")]
        loss = [float(m.group(1)) for ln in lines if (m := re.search(r"loss ([\d.]+)%", ln))]
        out["station_loss_pct"] = loss[-1] if loss else float("nan")
        out["status"] = lines[-1] if lines else err.strip()[-200:]
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, nargs="+", default=[100, 250])
    ap.add_argument("--seconds", type=float, default=20.0, help="measured window [s]")
    ap.add_argument("--warmup", type=float, default=5.0, help="warm-up [s]")
    args = ap.parse_args()
    print("| drones | station CPU (% of a core) | relay p50 | relay p99 | relay msgs "
          "| p99 at the loaded drones | lost station->drones | lost drones->station "
          "| load process CPU |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in args.drones:
        r = run(n, args.seconds, args.warmup)
        lat = r["lat"]
        p50, p99 = (np.percentile(lat, [50, 99]) if lat.size else (float("nan"),) * 2)
        bulk99 = np.percentile(r["bulk_lat"], 99) if r["bulk_lat"].size else float("nan")
        print(f"| {n} | {r['cpu_pct']:.0f} % | {p50:.1f} ms | {p99:.1f} ms | {lat.size} "
              f"| {bulk99:.1f} ms "
              f"| {r['lost_down']} of {r['got_down'] + r['lost_down']} "
              f"| {r['station_loss_pct']:.2f} % | {r['own_cpu_pct']:.0f} % |", flush=True)
        print(f"<!-- {r['status']} -->", file=sys.stderr)


if __name__ == "__main__":
    main()
