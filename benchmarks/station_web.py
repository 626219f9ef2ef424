"""Station with its web app under load: N drones, K dashboard clients and one viser client.

Run: ``python benchmarks/station_web.py [--drones 100] [--clients 5] [--seconds 20]``. Starts
``fgcs serve`` (viser on) as a subprocess, N simulated drones in a second process (as in
``station_load.py``: 10 Hz telemetry), K WebSocket clients on ``/ws`` and one viser client
through the ``/viser/ws`` proxy in this process, each on its own thread, and measures over the
window after a warm-up: station CPU % of one core, each client's update rate and the p99 of
the gaps between its updates. Prints a Markdown table for the README.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml
from station_load import ROOT, config, cpu_s
from websockets.sync.client import connect

sys.path.insert(0, str(ROOT))
from tests.web.browser import wait_until_up

FGCS = str(Path(sys.executable).with_name("fgcs"))
TOKEN = "bench-token"


def free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _drones(cfg_dict: dict, port: int, seconds: float) -> None:
    import asyncio

    from formation.config import parse_config
    from sim.swarm import Swarm, build_drones

    cfg = parse_config(cfg_dict)
    asyncio.run(Swarm(build_drones(cfg, 0), cfg.sim.dt_s).run(("127.0.0.1", port), seconds))


def listen(url: str, arrivals: list, stop: threading.Event, subprotocols=None) -> None:
    with connect(url, max_size=None, subprotocols=subprotocols) as ws:
        while not stop.is_set():
            try:
                ws.recv(timeout=1.0)
            except TimeoutError:
                continue
            arrivals.append(time.monotonic())


def run(n: int, clients: int, seconds: float, warmup_s: float) -> dict:
    import viser

    cfg = config(n)
    udp = free_port(socket.SOCK_DGRAM)
    cfg["station"] = {"links": [f"udpin:127.0.0.1:{udp}"]}
    http = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"web_{n}.yaml"
        path.write_text(yaml.safe_dump(cfg))
        server = subprocess.Popen([FGCS, "serve", "--config", str(path), "--port", str(http),
                                   "--token", TOKEN, "--record-dir", "none"], cwd=ROOT,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            wait_until_up(server, f"http://127.0.0.1:{http}")
            drones = mp.get_context("spawn").Process(
                target=_drones, args=(cfg, udp, warmup_s + seconds + 10))
            drones.start()
            stop = threading.Event()
            series = [[] for _ in range(clients + 1)]
            threads = [threading.Thread(target=listen, args=(
                f"ws://127.0.0.1:{http}/ws?token={TOKEN}", series[k], stop))
                for k in range(clients)]
            threads.append(threading.Thread(target=listen, args=(
                f"ws://127.0.0.1:{http}/viser/ws?token={TOKEN}", series[-1], stop,
                [f"viser-v{viser.__version__}"])))
            for t in threads:
                t.start()
            time.sleep(warmup_s)
            t0, c0 = time.monotonic(), cpu_s(server.pid)
            time.sleep(seconds)
            t1, c1 = time.monotonic(), cpu_s(server.pid)
            stop.set()
            for t in threads:
                t.join(timeout=10)
            drones.terminate()
            drones.join()
        finally:
            server.terminate()
            server.wait(timeout=30)
    rates, p99s = [], []
    for arr in series:
        a = np.array([x for x in arr if t0 <= x <= t1])
        rates.append(a.size / (t1 - t0))
        p99s.append(float(np.percentile(np.diff(a), 99)) * 1000 if a.size > 2 else float("nan"))
    return {"cpu_pct": 100 * (c1 - c0) / (t1 - t0), "rates": rates, "p99_ms": p99s}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, default=100)
    ap.add_argument("--clients", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--warmup", type=float, default=8.0)
    args = ap.parse_args()
    r = run(args.drones, args.clients, args.seconds, args.warmup)
    ws_rates, ws_p99 = r["rates"][:-1], r["p99_ms"][:-1]
    print("| drones | dashboard clients | station CPU (% of a core) | /ws rate per client "
          "(min-max) | /ws p99 gap (worst) | viser frames/s | viser p99 gap |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    print(f"| {args.drones} | {args.clients} | {r['cpu_pct']:.0f} % | "
          f"{min(ws_rates):.1f}-{max(ws_rates):.1f} Hz | {max(ws_p99):.0f} ms | "
          f"{r['rates'][-1]:.1f} | {r['p99_ms'][-1]:.0f} ms |")


if __name__ == "__main__":
    main()
