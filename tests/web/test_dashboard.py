"""The dashboard in a real browser: Playwright driving Debian's /usr/bin/chromium against
`fgcs demo` (the server plus 8 simulated drones on loopback) started as a process.

Screenshots of each step go to ``test-artifacts/`` (or $FGCS_ARTIFACTS)."""

import subprocess
import time
import urllib.request

import pytest
import yaml

from tests import FGCS, free_tcp_port
from tests.web.browser import (
    ARTIFACTS,
    ROOT,
    needs_chromium,
    new_page,
    opened,
    wait_until_up,
)

TOKEN = "browser-test-token"
pytestmark = needs_chromium


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """A finished sweep with its report, as `fgcs sweep` and `fgcs sweep report` leave it."""
    from sim.sweep.report import write_report
    from sim.sweep.runner import run_sweep
    from sim.sweep.spec import load_sweep

    root = tmp_path_factory.mktemp("sweeps")
    spec = root / "tiny.yaml"
    spec.write_text(yaml.safe_dump({"name": "tiny", "base": str(ROOT / "configs" /
                                                                 "delta_3.yaml"),
                                    "duration_s": 5, "seeds": 2}))
    write_report(run_sweep(load_sweep(spec), root / "tiny", progress=False,
                           say=lambda s: None).out)
    return root


@pytest.fixture(scope="module")
def server(sweeps):
    port = free_tcp_port()
    proc = subprocess.Popen([FGCS, "demo", "--port", str(port), "--speedup", "2", "--token",
                             TOKEN, "--sweep-dir", str(sweeps)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    base = f"http://127.0.0.1:{port}"
    wait_until_up(proc, base, "the demo server")
    yield base
    proc.terminate()
    proc.wait(timeout=20)


@pytest.fixture(scope="module")
def page(server):
    with opened(f"{server}/?token={TOKEN}") as pg:
        pg.on("dialog", lambda d: d.accept())  # the operator confirms (on a click, never at load)
        yield pg


def shot(pg, name):
    pg.screenshot(path=str(ARTIFACTS / f"dashboard_{name}.png"), full_page=True)


def test_the_dashboard_lists_8_vehicles_and_its_plots_move(page):
    page.wait_for_selector("#fleet tbody tr:nth-child(8)", timeout=20_000)
    assert page.locator("#fleet tbody tr").count() == 8
    assert page.locator("#conn").inner_text() == "live"
    # the simulated drones' honest state: guided, a 3D fix, a battery (issue 14)
    page.wait_for_function("""() => [...document.querySelectorAll('#fleet td[data-gps]')]
        .every(td => td.dataset.gps === '3') && [...document.querySelectorAll(
        '#fleet td[data-battery]')].every(td => Number(td.dataset.battery) > 90)""",
                           timeout=20_000)
    assert {m.get_attribute("data-mode") for m in page.locator("#fleet td[data-mode]").all()} \
        == {"GUIDED"}
    # the table is patched where it changed, not rebuilt: a row's checkbox (that a click may be
    # on) stays the same element while the numbers beside it move
    box = page.locator("#fleet input[data-select='1']").element_handle()
    first = page.locator("#fleet tbody tr:first-child td:nth-child(3)").inner_text()
    page.wait_for_function(f"document.querySelector('#fleet tbody tr:first-child "
                           f"td:nth-child(3)').textContent !== '{first}'", timeout=10_000)
    assert box.evaluate("el => el.isConnected")
    points = page.locator("#plot-error").get_attribute("data-points")
    page.wait_for_timeout(1500)
    later = page.locator("#plot-error").get_attribute("data-points")
    assert int(later) > int(points) > 0
    assert page.locator("#plot-error canvas").count() == 1
    assert page.locator("#graph line[data-edge]").count() == 7
    # compact legends: one entry per colour (a drone's x̄̇ and x̄̇_d share one), on one line
    page.wait_for_function("document.querySelectorAll('#plot-rate .plot-legend span')"
                           ".length === 8")
    assert page.locator("#plot-rate .plot-legend span").all_inner_texts() == \
        [str(i) for i in range(1, 9)]
    assert page.locator("#plot-error .plot-legend span").count() == 7  # one per edge
    for panel in ("plot-error", "plot-rate", "plot-amp", "plot-speed"):
        assert page.locator(f"#{panel} .plot-legend").bounding_box()["height"] < 20, panel
    assert page.locator("#plot-rate .u-legend").count() == 0  # uPlot's own, two rows, gone
    shot(page, "1_live")


def test_a_broken_config_shows_the_field_error_and_changes_nothing(page, tmp_path):
    bad = yaml.safe_load((ROOT / "configs/default_8.yaml").read_text())
    bad["graph"]["edges"][2] = [3, 9]
    f = tmp_path / "broken.yaml"
    f.write_text(yaml.safe_dump(bad))
    page.set_input_files("#config-file", str(f))
    page.wait_for_selector("#config-errors li")
    assert "graph.edges[2]: drone 9 is not in drones" in page.locator("#config-errors").inner_text()
    assert page.locator("#apply").is_disabled()
    assert page.locator("#revision").inner_text() == "0"
    shot(page, "2_broken_config")


def test_a_good_config_shows_its_diff_and_the_drones_report_the_new_revision(page, tmp_path):
    good = yaml.safe_load((ROOT / "configs/default_8.yaml").read_text())
    good["drones"][7]["path"]["origin_m"] = [0.0, 170.0]
    f = tmp_path / "good.yaml"
    f.write_text(yaml.safe_dump(good))
    page.set_input_files("#config-file", str(f))
    page.wait_for_selector("#config-diff li")
    assert "drone 8 path" in page.locator("#config-diff").inner_text()
    shot(page, "3_diff")
    page.click("#apply")
    page.wait_for_selector("#apply-results tr[data-drone]", timeout=20_000)
    assert "applied: revision 1" in page.locator("#apply-results").inner_text()
    assert page.locator("#apply-results tr.ok").count() == 8
    page.wait_for_function("""() => [...document.querySelectorAll('#fleet tbody tr')]
        .every(tr => tr.querySelector('td[data-rev]').textContent === '1')""", timeout=10_000)
    assert page.locator("#revision").inner_text() == "1"
    shot(page, "4_applied")


def test_deleting_an_edge_marks_the_graph(page):
    page.fill("#edges", "1-2, 2-3, 3-4, 3-5, 4-6, 5-7")  # 6-8 deleted: 8 is cut off
    page.click("#edges-check")
    page.wait_for_selector("#graph line[data-proposed='removed']", state="attached")
    assert page.locator("#graph line[data-proposed='removed']").get_attribute(
        "data-edge") == "6-8"
    # the graph marks the edit as it is sent; the check's answer (the diff) comes after it
    page.wait_for_function("document.querySelector('#edges-result').textContent"
                           ".includes('disconnected')", timeout=20_000)
    shot(page, "5_edge_deleted")
    page.fill("#edges", "1-2, 2-3, 3-4, 3-5, 4-6, 5-7, 7-8")  # re-attach 8 through 7
    page.click("#edges-apply")
    page.wait_for_selector("#edges-result tr[data-drone]", timeout=20_000)
    assert "applied: revision 2" in page.locator("#edges-result").inner_text()
    page.wait_for_selector("#graph line[data-edge='7-8']:not([data-proposed])", state="attached")
    assert page.locator("#graph line[data-edge='6-8']").count() == 0
    shot(page, "6_edge_moved")


def test_the_viser_page_connects_through_the_proxy_and_shows_8_drones(page, server):
    import json

    def scene():
        req = urllib.request.Request(f"{server}/api/scene",
                                     headers={"Authorization": f"Bearer {TOKEN}"})
        return json.load(urllib.request.urlopen(req, timeout=5))

    viser_page = page.context.new_page()
    logs = []
    viser_page.on("console", lambda m: logs.append(m.text))
    href = page.locator("#viser-link").get_attribute("href")  # the dashboard's own link
    assert href.startswith("/viser/?token=")
    viser_page.goto(f"{server}{href}")
    end = time.monotonic() + 30
    while not any(t.startswith("Connected!") for t in logs):
        assert time.monotonic() < end, logs
        viser_page.wait_for_timeout(200)
    assert "/viser/ws?token=" in next(t for t in logs if t.startswith("Connected!"))
    stats = scene()
    assert stats["drones"] == 8 and stats["proxied"]["clients"] >= 1
    # the camera follows the formation: after a minute of flight (the drones 500 m down
    # their lines from where the camera started), every drone is in this viewer's image. The
    # wait is for the flight, not a bound on it: at 2x it is 30 s, but a machine whose cores
    # are busy flies it slower (a minute and more with four processes on two cores)
    end = time.monotonic() + 180
    while (flight := json.load(urllib.request.urlopen(urllib.request.Request(
            f"{server}/api/history", headers={"Authorization": f"Bearer {TOKEN}"}),
            timeout=5))["flight_s"]) < 60.0:
        assert time.monotonic() < end, flight
        viser_page.wait_for_timeout(500)
    end = time.monotonic() + 15
    while 8 not in (seen := scene()["in_view"]):
        assert time.monotonic() < end, seen
        viser_page.wait_for_timeout(300)
    assert scene()["following"] is True
    viser_page.wait_for_timeout(2000)  # a few frames of trails
    viser_page.screenshot(path=str(ARTIFACTS / "viser_scene.png"))
    viser_page.close()


def test_a_wrong_token_asks_for_the_right_one_and_stops_retrying(page, server):
    errors: list = []
    other = new_page(page.context.browser, errors)
    other.goto(f"{server}/?token=not-the-token")
    other.wait_for_selector("#token-banner:not([hidden])", timeout=20_000)
    assert other.locator("#conn").inner_text() == "bad token"
    attempts = other.evaluate("wsAttempts")
    other.wait_for_timeout(3000)  # it used to retry the WebSocket every second, forever
    assert other.evaluate("wsAttempts") == attempts == 1
    other.fill("#token-input", TOKEN)
    other.click("#token-form button")
    other.wait_for_function("document.querySelector('#conn').textContent === 'live'",
                            timeout=20_000)
    assert other.locator("#token-banner").is_hidden()
    other.context.close()
    assert errors == []


def test_the_sessions_card_lists_sweeps_with_their_report(page):
    row = page.locator("#sweeps tr[data-sweep='tiny']")
    row.wait_for(timeout=10_000)
    assert "2/2" in row.inner_text() and "delta_3" in row.inner_text()
    with page.context.expect_page() as opened:
        row.locator("a", has_text="report").click()
    report = opened.value
    report.wait_for_load_state()
    assert report.locator("h1").inner_text() == "Sweep tiny"
    report.close()
    shot(page, "sweeps")


def test_a_page_opened_mid_flight_starts_from_the_history_in_flight_seconds(page, server):
    """A second operator opening the dashboard sees the formation's past at once (the station
    keeps 10 minutes at 1 Hz), on an axis of flight seconds: the demo flies at 2x, so 8 s of
    the station's time are about 16 s of flight."""
    import json

    def history():
        req = urllib.request.Request(f"{server}/api/history",
                                     headers={"Authorization": f"Bearer {TOKEN}"})
        return json.loads(urllib.request.urlopen(req, timeout=5).read())

    def boot_s():  # drone 1's own clock, from its last FORMATION_STATUS
        req = urllib.request.Request(f"{server}/api/vehicles/1",
                                     headers={"Authorization": f"Bearer {TOKEN}"})
        return json.loads(urllib.request.urlopen(req, timeout=5).read())["status"][
            "time_boot_ms"] / 1000.0

    def tolerance(drone_s):  # a status period and a relay round or two
        return 0.1 * drone_s + 1.5

    first, boot0, wall0 = history(), boot_s(), time.monotonic()
    # the swarm flies at 2x, slower on a busy machine: wait until the drones' clock is far
    # enough ahead of the wall's that an axis in wall seconds would fail the check below
    time.sleep(8.0)
    while (drone := boot_s() - boot0) - (time.monotonic() - wall0) < tolerance(drone) + 1.0:
        assert time.monotonic() - wall0 < 60.0, (
            f"the swarm flew {drone:.1f} s in {time.monotonic() - wall0:.1f} s of wall time: "
            "too near real time to tell flight seconds from wall seconds")
        time.sleep(1.0)
    later, boot1 = history(), boot_s()
    assert len(later["samples"]) >= len(first["samples"]) + 6  # about one a station second
    flown, drone = later["flight_s"] - first["flight_s"], boot1 - boot0
    # the drones' time, not the wall's: as much as drone 1's own clock advanced
    assert abs(flown - drone) < tolerance(drone), (flown, drone)
    times = [s["flight_s"] for s in later["samples"]]
    assert times == sorted(times)
    other = page.context.new_page()
    other.goto(f"{server}/?token={TOKEN}")
    other.wait_for_function("Number(document.querySelector('#plot-error').dataset.points) "
                            f">= {len(later['samples'])}", timeout=10_000)
    view = other.evaluate("Plots.view('plot-error')")
    # flight seconds (not a Unix time), a 10-minute window, the history's first sample kept
    assert later["flight_s"] - 1.0 < view["max"] < later["flight_s"] + 30.0, view
    assert view["first"] <= times[0] + 1e-6, view
    assert view["min"] == max(view["max"] - 600, view["first"]), view  # the flight or 10 min
    other.close()


def test_the_fleet_table_on_a_1366_px_screen_shows_the_formation_first_sysid_pinned(page,
                                                                                     server):
    small = page.context.browser.new_context(viewport={"width": 1366, "height": 768}).new_page()
    small.goto(f"{server}/?token={TOKEN}")
    small.wait_for_selector("#fleet tbody tr:nth-child(8) td[data-gap]", timeout=20_000)
    box = small.locator("#fleet").locator("xpath=..").bounding_box()  # the scrolling card
    heads = small.locator("#fleet thead th")
    names = [h.inner_text() for h in heads.all()]
    assert names[1:7] == ["sysid", "x̄ [m]", "gap [m]", "A [m]", "φ [m]", "e [m]"], names
    for k in range(1, 7):  # the formation's columns are in view without scrolling
        b = heads.nth(k).bounding_box()
        assert b["x"] + b["width"] <= box["x"] + box["width"] + 1, (names[k], b, box)
    # read in one go in the page: the rows are re-rendered ten times a second, so an element
    # looked up from here can be replaced before it is measured
    gaps = small.evaluate("""[...document.querySelectorAll('#fleet td[data-gap]')]
        .map(td => td.dataset.gap === '' ? null : Number(td.dataset.gap))""")
    assert all(g >= 0 for g in gaps if g is not None) and any(g is not None for g in gaps)
    small.locator("#fleet").locator("xpath=..").evaluate("el => el.scrollLeft = el.scrollWidth")
    small.wait_for_timeout(200)
    sysid = small.evaluate("""(() => { const r = document.querySelector(
        "#fleet tbody tr:first-child td[data-col='sysid']").getBoundingClientRect();
        return {x: r.x, width: r.width}; })()""")
    assert box["x"] <= sysid["x"] < box["x"] + 60, (sysid, box)  # pinned while scrolled
    small.screenshot(path=str(ARTIFACTS / "dashboard_1366.png"))
    small.context.close()
