"""A recorded flight replayed on the dashboard in a real browser (Debian's chromium):
`fgcs replay TLOG --serve` started as a process; play/pause, speed, seek, back to live.

Screenshots go to ``test-artifacts/`` (or $FGCS_ARTIFACTS)."""

import asyncio
import json
import subprocess
import urllib.request
from pathlib import Path

import pytest

from formation.config import load_config
from tests import FGCS, free_tcp_port
from tests.gcs.flights import fly
from tests.web.browser import (
    ARTIFACTS,
    ROOT,
    needs_chromium,
    opened,
    wait_until_up,
)

pytestmark = needs_chromium
TOKEN = "replay-browser-token"
DELTA = ROOT / "configs" / "delta_3.yaml"
FLIGHT = {}  # the recorded flight's tlog, for the report test


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    d = tmp_path_factory.mktemp("flight")
    station, _ = asyncio.run(fly(load_config(DELTA), 60.0, 4.0, record_dir=d))  # 15 s wall
    tlog = Path(station.links[0].tlog.path)
    FLIGHT["tlog"] = tlog
    port = free_tcp_port()
    proc = subprocess.Popen([FGCS, "replay", str(tlog), "--serve", "--port", str(port),
                             "--token", TOKEN, "--config", str(DELTA)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    base = f"http://127.0.0.1:{port}"
    wait_until_up(proc, base, "the replay server")
    yield base
    proc.terminate()
    proc.wait(timeout=20)


def api(base, path):
    req = urllib.request.Request(f"{base}{path}", headers={"Authorization": f"Bearer {TOKEN}"})
    return json.load(urllib.request.urlopen(req, timeout=5))


def test_the_replay_bar_plays_pauses_seeks_and_goes_back_to_live(server):
    with opened(f"{server}/?token={TOKEN}") as page:
        page.wait_for_selector("#replay-bar:not([hidden])", timeout=10_000)
        assert page.locator("#replay-pill").is_visible()
        assert "replay of" in page.locator("#replay-source").inner_text()
        page.wait_for_selector("#fleet tbody tr:nth-child(3)", timeout=10_000)
        assert page.locator("#revision").inner_text() == "replay"
        # the live-only controls are dimmed and inert
        assert page.locator("#engage").evaluate("e => getComputedStyle(e).opacity") == "0.4"
        assert api(server, "/api/scene")["drones"] == 3  # the 3D scene shows the replay too
        page.wait_for_function("() => Number(document.getElementById('plot-error')"
                               ".dataset.points || 0) > 5", timeout=10_000)
        shot = lambda name: page.screenshot(path=str(ARTIFACTS / f"replay_{name}.png"),  # noqa
                                            full_page=True)
        shot("1_playing")

        page.click("#replay-play")  # pause
        page.wait_for_function("() => document.getElementById('replay-play').textContent"
                               " === 'Play'")
        t = api(server, "/api/replay")["t_s"]
        page.wait_for_timeout(600)
        assert api(server, "/api/replay")["t_s"] == t

        page.select_option("#replay-speed", "5")
        page.wait_for_function("() => document.getElementById('replay-speed').value === '5'")
        assert api(server, "/api/replay")["speed"] == 5.0

        page.locator("#replay-seek").fill("12")  # seek forward while paused
        page.wait_for_function("() => document.getElementById('replay-time').textContent"
                               ".startsWith('0:12')", timeout=10_000)
        st = api(server, "/api/replay")
        assert 11.9 <= st["t_s"] <= 12.0 and st["epoch"] == 1
        # the plots were cleared and refilled from the new time only
        page.wait_for_timeout(500)
        assert int(page.locator("#plot-error").get_attribute("data-points")) < 15
        shot("2_sought")

        page.click("#replay-play")  # play at 5x to the end
        page.wait_for_function("() => document.getElementById('replay-note').textContent"
                               " === 'end of recording'", timeout=15_000)
        shot("3_end")

        page.click("#replay-stop")
        page.wait_for_selector("#replay-bar", state="hidden", timeout=10_000)
        assert api(server, "/api/replay") == {"active": False}
        assert page.locator("#engage").evaluate("e => getComputedStyle(e).opacity") == "1"
        shot("4_live")


def test_the_flight_report_of_that_flight_renders_in_the_browser(server, tmp_path):
    """`fgcs report` of the recorded tlog, opened as a file: the metrics table first, every
    figure loaded (the README's report screenshot is this page)."""
    out = tmp_path / "report.html"
    r = subprocess.run([FGCS, "report", str(FLIGHT["tlog"]), "--out", str(out), "--config",
                        str(DELTA)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with opened(out.as_uri()) as page:
        page.wait_for_load_state("load")
        first = page.evaluate("document.querySelector('h1').nextElementSibling?.tagName")
        assert page.locator("table").count() >= 1 and page.locator("img").count() >= 2, first
        assert page.evaluate("[...document.images].every(i => i.complete && i.naturalWidth)")
        page.screenshot(path=str(ARTIFACTS / "report.png"), full_page=False)
