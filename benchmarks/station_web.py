"""Station with its web app under load: N drones, K dashboard clients and one viser client.

Run: ``python benchmarks/station_web.py [--drones 100] [--clients 5] [--seconds 20]
[--browser both|gpu|software|none]``. Starts ``fgcs serve`` (viser on) as a subprocess, N
simulated drones in a second process (as in ``station_load.py``: 10 Hz telemetry), K WebSocket
clients on ``/ws`` and one viser client through the ``/viser/ws`` proxy in this process, each on
its own thread, and measures over the window after a warm-up: station CPU % of one core, each
client's update rate and the p99 of the gaps between its updates. Then the same again with
Debian's chromium showing the dashboard (its map card drawing every drone at the /ws rate) as
one more client, once per compositing mode:

- ``gpu``: GPU compositing, as chromium runs on a machine with a GPU. This machine has none, so
  SwiftShader stands in for it (``--ignore-gpu-blocklist --use-angle=swiftshader``): the GPU
  process's work runs on the same two cores, which makes it the pessimistic case of a GPU.
- ``software``: software compositing (the browser tests' ``--disable-gpu``, and chromium's own
  choice on a machine without a GPU): every WebGL frame the map renders is read back to the
  renderer's main thread (``GLES2::ReadPixels`` in the frame's commit), which waits for the GPU
  process to finish drawing it.

For each it prints the compositing chromium reports (CDP ``SystemInfo``), the browser's main
thread busy (the Performance API's long-task time over the window: the share of it spent in
tasks of 50 ms and more), the renderer's and all of chromium's CPU, the seconds from opening
the page to every drone drawn, how often the page drew its views (table, graph, plots, map,
paced to a tenth of its main thread), and the station's CPU beside the first run's. Prints a
Markdown table for the README.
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
FIRST_DRAW_S = 60  # the longest the page may take to draw every drone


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


LONG_TASKS_JS = """
window.__longTaskMs = 0;
new PerformanceObserver(list => {
  for (const e of list.getEntries()) window.__longTaskMs += e.duration;
}).observe({ type: "longtask", buffered: true });
"""


def chromium_cpu_s(only: bytes | None = None) -> float:
    """CPU seconds of chromium's processes, or of those whose command line has ``only``
    (``--type=renderer``: the page's main thread and its workers, MapLibre's tiling and the
    compositor)."""
    total = 0.0
    for proc in Path("/proc").iterdir():
        try:
            cmd = (proc / "cmdline").read_bytes()
            if b"chromium" in cmd and (only is None or only in cmd):
                total += cpu_s(int(proc.name))
        except (OSError, ValueError):
            continue
    return total


# chromium's switches per compositing mode (see the module docstring)
SWIFTSHADER_GPU = ["--ignore-gpu-blocklist", "--use-angle=swiftshader"]


def browser_args(mode: str) -> list[str]:
    from tests.web.browser import CHROMIUM_ARGS

    if mode == "software":
        return CHROMIUM_ARGS
    return [a for a in CHROMIUM_ARGS if a != "--disable-gpu"] + SWIFTSHADER_GPU


def _browser(base: str, mode: str):
    """Chromium on the dashboard, its map drawing: (page, its compositing, close)."""
    from playwright.sync_api import sync_playwright

    from tests.web.browser import CHROMIUM

    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=CHROMIUM, args=browser_args(mode))
    status = browser.new_browser_cdp_session().send("SystemInfo.getInfo")["gpu"]["featureStatus"]
    page = browser.new_context(viewport={"width": 1500, "height": 1000}).new_page()
    page.add_init_script(LONG_TASKS_JS)
    page.goto(f"{base}/?token={TOKEN}")
    return page, status["gpu_compositing"], lambda: (browser.close(), pw.stop())


def run(n: int, clients: int, seconds: float, warmup_s: float, browser: str | None = None
        ) -> dict:
    import viser

    cfg = config(n)
    udp = free_port(socket.SOCK_DGRAM)
    cfg["station"] = {"links": [f"udpin:127.0.0.1:{udp}"]}
    http = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"web_{n}.yaml"
        path.write_text(yaml.safe_dump(cfg))
        # its log to a file: 100 drones raise alerts enough to fill a pipe nobody reads, and a
        # station blocked writing its log neither serves nor stops
        log = (Path(tmp) / "serve.log").open("w+")
        server = subprocess.Popen([FGCS, "serve", "--config", str(path), "--port", str(http),
                                   "--token", TOKEN, "--record-dir", "none"], cwd=ROOT,
                                  stdout=subprocess.DEVNULL, stderr=log, text=True)
        try:
            wait_until_up(server, f"http://127.0.0.1:{http}", log=log)
            drones = mp.get_context("spawn").Process(  # long enough for a slow first draw
                target=_drones, args=(cfg, udp, warmup_s + seconds + FIRST_DRAW_S + 10))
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
            page = compositing = first_draw_s = None
            if browser is not None:
                opened = time.monotonic()
                page, compositing, close = _browser(f"http://127.0.0.1:{http}", browser)
                page.wait_for_function(f"FormationMap.drawn().length >= {n}",
                                       timeout=FIRST_DRAW_S * 1000, polling=100)
                first_draw_s = time.monotonic() - opened
            time.sleep(warmup_s)
            if page is not None:
                long0, draws0 = page.evaluate("[window.__longTaskMs, Dashboard.draws]")
            t0, c0 = time.monotonic(), cpu_s(server.pid)
            r0, b0 = chromium_cpu_s(b"--type=renderer"), chromium_cpu_s()
            if page is not None:
                page.wait_for_timeout(seconds * 1000)  # the page's own loop runs meanwhile
            else:
                time.sleep(seconds)
            t1, c1 = time.monotonic(), cpu_s(server.pid)
            r1, b1 = chromium_cpu_s(b"--type=renderer"), chromium_cpu_s()
            busy = markers = draws_hz = None
            if page is not None:
                long1, draws1 = page.evaluate("[window.__longTaskMs, Dashboard.draws]")
                busy = 100 * (long1 - long0) / ((t1 - t0) * 1000)
                draws_hz = (draws1 - draws0) / (t1 - t0)
                markers = page.evaluate("FormationMap.drawn().length")
                close()
            stop.set()
            for t in threads:
                t.join(timeout=10)
            drones.terminate()
            drones.join()
        finally:
            server.terminate()
            server.wait(timeout=30)
            log.close()
    rates, p99s = [], []
    for arr in series:
        a = np.array([x for x in arr if t0 <= x <= t1])
        rates.append(a.size / (t1 - t0))
        p99s.append(float(np.percentile(np.diff(a), 99)) * 1000 if a.size > 2 else float("nan"))
    return {"cpu_pct": 100 * (c1 - c0) / (t1 - t0), "rates": rates, "p99_ms": p99s,
            "browser_busy_pct": busy, "markers": markers, "compositing": compositing,
            "draws_hz": draws_hz,
            "first_draw_s": first_draw_s, "renderer_cpu_pct": 100 * (r1 - r0) / (t1 - t0),
            "chromium_cpu_pct": 100 * (b1 - b0) / (t1 - t0)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, default=100)
    ap.add_argument("--clients", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--warmup", type=float, default=8.0)
    ap.add_argument("--browser", choices=("both", "gpu", "software", "none"), default="both",
                    help="chromium's compositing modes to measure besides the run without it")
    args = ap.parse_args()
    modes = {"both": ["gpu", "software"], "none": []}.get(args.browser, [args.browser])
    print("| drones | dashboard clients | browser (map card) | station CPU (% of a core) | "
          "/ws rate per client (min-max) | /ws p99 gap (worst) | viser frames/s | "
          "viser p99 gap | browser main thread in long tasks | page CPU (renderer, % of a "
          "core) | chromium CPU (all processes) | page open to every drone drawn | views drawn per "
          "second |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for browser in [None, *modes]:
        r = run(args.drones, args.clients, args.seconds, args.warmup, browser)
        ws_rates, ws_p99 = r["rates"][:-1], r["p99_ms"][:-1]
        who = "none" if browser is None else f"chromium, {browser} (gpu_compositing: " \
            f"{r['compositing']})"
        shown = (f"{r['browser_busy_pct']:.1f} % ({r['markers']} drones drawn) | "
                 f"{r['renderer_cpu_pct']:.0f} % | {r['chromium_cpu_pct']:.0f} % | "
                 f"{r['first_draw_s']:.1f} s | {r['draws_hz']:.1f}" if browser
                 else "- | - | - | - | -")
        print(f"| {args.drones} | {args.clients} | {who} | "
              f"{r['cpu_pct']:.0f} % | {min(ws_rates):.1f}-{max(ws_rates):.1f} Hz | "
              f"{max(ws_p99):.0f} ms | {r['rates'][-1]:.1f} | {r['p99_ms'][-1]:.0f} ms | "
              f"{shown} |", flush=True)


if __name__ == "__main__":
    main()
