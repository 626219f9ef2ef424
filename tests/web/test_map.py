"""The map card in a real browser: `fgcs demo --basemap` with a raster PMTiles file this test
writes itself (the `pmtiles` package), served by byte range; MapLibre in Debian's chromium
draws its tiles under the eight drones. Without a basemap: a metric grid. A bad basemap is
one line and exit status 2."""

import contextlib
import io
import json
import math
import subprocess
import urllib.error
import urllib.request

import pymap3d
import pytest

from tests import FGCS, free_tcp_port
from tests.web.browser import (
    ARTIFACTS,
    ROOT,
    needs_chromium,
    opened,
    wait_until_up,
)

TOKEN = "map-test-token"
HOME = (37.1773, -3.5986)  # default_8's home (lat, lon)
TILE_RGB = (255, 0, 255)  # magenta: nothing else on the page is


def _tile_xy(lat_deg: float, lon_deg: float, z: int) -> tuple[int, int]:
    n = 2 ** z
    x = int((lon_deg + 180.0) / 360.0 * n)
    lat = math.radians(lat_deg)
    y = int((1.0 - math.asinh(math.tan(lat)) / math.pi) / 2.0 * n)
    return x, y


def write_basemap(path) -> int:
    """A raster PMTiles v3 file of solid magenta PNG tiles, zooms 12-19, three tiles either side
    of home; returns the number of tiles."""
    from PIL import Image
    from pmtiles.tile import Compression, TileType, zxy_to_tileid
    from pmtiles.writer import Writer

    buf = io.BytesIO()
    Image.new("RGB", (256, 256), TILE_RGB).save(buf, format="PNG")
    png = buf.getvalue()
    ids = []
    for z in range(12, 20):
        cx, cy = _tile_xy(*HOME, z)
        ids += [zxy_to_tileid(z, x, y) for x in range(cx - 3, cx + 4)
                for y in range(cy - 3, cy + 4)]
    with open(path, "wb") as f:
        w = Writer(f)
        for tid in sorted(ids):
            w.write_tile(tid, png)
        w.finalize({"tile_type": TileType.PNG, "tile_compression": Compression.NONE,
                    "min_zoom": 12, "max_zoom": 19,
                    "min_lon_e7": int((HOME[1] - 0.1) * 1e7),
                    "min_lat_e7": int((HOME[0] - 0.1) * 1e7),
                    "max_lon_e7": int((HOME[1] + 0.1) * 1e7),
                    "max_lat_e7": int((HOME[0] + 0.1) * 1e7),
                    "center_zoom": 16, "center_lon_e7": int(HOME[1] * 1e7),
                    "center_lat_e7": int(HOME[0] * 1e7)}, {"name": "test magenta"})
    return len(ids)


def _get(url: str, headers=None):
    req = urllib.request.Request(url, headers={"Authorization": f"Bearer {TOKEN}",
                                               **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, r.headers, r.read()
    except urllib.error.HTTPError as e:  # an answer too: its status is what is tested
        return e.code, e.headers, e.read()


@contextlib.contextmanager
def _demo(*extra):
    """`fgcs demo` (8 drones at 2x) on a free port: its base URL; stopped on leaving."""
    port = free_tcp_port()
    proc = subprocess.Popen([FGCS, "demo", "--port", str(port), "--speedup", "2", "--token",
                             TOKEN, "--quiet", *extra], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        base = f"http://127.0.0.1:{port}"
        wait_until_up(proc, base, "the demo server")
        yield base
    finally:
        proc.terminate()
        proc.wait(timeout=20)


@contextlib.contextmanager
def _map_page(base: str):
    """The dashboard in chromium once its map draws the 8 drones; no page error, and no
    warning from the page's scripts (MapLibre's included), on leaving."""
    with opened(f"{base}/?token={TOKEN}") as page:
        warnings: list[str] = []
        page.on("console", lambda m: m.type == "warning" and warnings.append(m.text))
        page.wait_for_function("FormationMap.drawn().length === 8", timeout=30000)
        yield page
        # chromium's own GL driver notes (software WebGL: "GPU stall due to ReadPixels") are
        # not the page's
        ours = [w for w in warnings if "GL Driver Message" not in w]
        assert ours == [], ours[:5]


@needs_chromium
def test_the_map_draws_drones_over_an_offline_pmtiles_basemap_read_by_range(tmp_path):
    from PIL import Image

    tiles = tmp_path / "magenta.pmtiles"
    write_basemap(tiles)
    with _demo("--basemap", str(tiles)) as base:
        # the station serves the file by byte range, as the page's pmtiles reader asks
        status, headers, body = _get(f"{base}/api/basemap", {"Range": "bytes=0-126"})
        assert status == 206 and len(body) == 127 and body[:7] == b"PMTiles"
        assert headers["Content-Range"] == f"bytes 0-126/{tiles.stat().st_size}"
        with _map_page(base) as page:
            page.wait_for_function("formationMap.isSourceLoaded('basemap') && "
                                   "formationMap.areTilesLoaded()", timeout=30000)
            page.wait_for_timeout(500)  # the frame after the last tile
            shot = page.locator("#map").screenshot(path=str(ARTIFACTS / "map-basemap.png"))
            raw = Image.open(io.BytesIO(shot)).convert("RGB").tobytes()
            px = [raw[k:k + 3] for k in range(0, len(raw), 3)]
            magenta = px.count(bytes(TILE_RGB)) / len(px)
            assert magenta > 0.3, magenta  # the tiles are drawn (under paths and drones)
            page.wait_for_function(
                "document.getElementById('map-info').textContent === 'basemap: PMTiles'")
            # every drone is drawn inside the map (fit and follow by default), north up
            box = page.locator("#map").bounding_box()
            drawn = page.evaluate("FormationMap.drawn()")
            assert sorted(d["sysid"] for d in drawn) == list(range(1, 9))
            for d in drawn:
                assert 0 <= d["point"]["x"] <= box["width"], d
                assert 0 <= d["point"]["y"] <= box["height"], d
            assert page.evaluate("formationMap.getBearing()") == 0
            # a drone's worst severity is marked (warnings and errors ring it, as they colour its
            # fleet row): the demo's drones ahead sit at the amplitude cap at first, an info
            # alert, which colours neither
            page.wait_for_function("FormationMap.drawn().some(d => d.alert === 'info')",
                                   timeout=15000)
            marked = page.evaluate("""() => {  // one read: both views drew the same state
                const d = FormationMap.drawn().find(d => d.alert === "info");
                const row = document.querySelector(`#fleet tr[data-sysid='${d.sysid}']`);
                return { sysid: d.sysid, alerts: d.alerts, row: row.className, ring: d.ring };
            }""")
            assert f"drone {marked['sysid']}: amplitude at its cap" in marked["alerts"], marked
            assert "ok" in marked["row"].split() and marked["ring"] is None, marked
            # hovering an arrow shows its drone's alerts; a click selects it in the fleet table
            assert _point_at(page, box, 3, page.mouse.move, "document.querySelector("
                             "'.map-tip')?.innerText").startswith("drone 3")
            _point_at(page, box, 3, page.mouse.click,
                      "document.querySelector('#fleet input[data-select=\"3\"]').checked")
            page.wait_for_function("FormationMap.drawn().find(d => d.sysid === 3)?.sel",
                                   timeout=3000)


def _point_at(page, box: dict, sysid: int, act, outcome: str):
    """Move to or click on a drone's arrow where it is drawn now, until ``outcome`` (a JS
    expression) is true: its value. The drones fly on (at the demo's 2x, ~30 px a second
    here), so the point is read just before, and tried again if the arrow had moved away from
    under the pointer (a tooltip goes when its drone leaves the pointer)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    for _ in range(5):
        d = page.evaluate(f"FormationMap.drawn().find(d => d.sysid === {sysid})")
        act(box["x"] + d["point"]["x"], box["y"] + d["point"]["y"])
        try:
            return page.wait_for_function(outcome, timeout=1000).json_value()
        except PlaywrightTimeout:
            continue
    raise AssertionError(f"pointing at drone {sysid} never gave {outcome}")


@needs_chromium
def test_without_a_basemap_the_map_is_a_metric_grid_and_its_geometry_is_the_enu_plane():
    with _demo() as base:
        _, _, body = _get(f"{base}/api/map")
        d = json.loads(body)
        assert d["basemap"] is False and d["grid_m"] == 100.0
        assert len(d["grid"]["features"]) > 4 and len(d["paths"]["features"]) == 8
        for f in d["drones"]["features"]:  # WGS84 of the monitor's own ENU fix
            lon, lat = f["geometry"]["coordinates"]
            e, n, _ = pymap3d.geodetic2enu(lat, lon, 720.0, HOME[0], HOME[1], 720.0)
            p = f["properties"]
            assert abs(e - p["east_m"]) < 0.05 and abs(n - p["north_m"]) < 0.05
        assert {(f["properties"]["a"], f["properties"]["b"]) for f in d["edges"]["features"]} \
            <= {(1, 2), (2, 3), (3, 4), (3, 5), (4, 6), (5, 7), (6, 8)}
        status, *_ = _get(f"{base}/api/basemap")
        assert status == 404
        with _map_page(base) as page:
            # the geometry arrives once a second, the drones with the live state
            page.wait_for_function(
                "document.getElementById('map-info').textContent === 'grid 100 m'")
            # drawn: in the source's tiles (between a setData and its re-tiling there are none)
            page.wait_for_function("formationMap.querySourceFeatures('grid').length > 4")
            # the drones ahead start at the amplitude cap: their ±A envelopes are painted
            page.wait_for_function("FormationMap.envelopes() >= 2", timeout=15000)
            page.locator("#map").screenshot(path=str(ARTIFACTS / "map-grid.png"))
            # a warning or an error rings its drone on the live layer, in its colour; an info
            # does not (one state painted and read back in one go: the next draw repaints)
            rings = page.evaluate("""() => {
                const c = formationMap.getCenter(), at = dx => ({ lat_deg: c.lat,
                    lon_deg: c.lng + dx, course_deg: 90 });
                FormationMap.live({ edges: [], vehicles: [
                    { sysid: 1, lost: true, telemetry: at(-0.001) },
                    { sysid: 2, telemetry: at(0) }, { sysid: 3, telemetry: at(0.001) }],
                  alerts: [{ sysid: 2, severity: "warning", text: "w" },
                           { sysid: 3, severity: "info", text: "i" }] });
                const canvas = document.querySelector("#map canvas.map-live");
                const k = canvas.width / canvas.clientWidth, img = canvas.getContext("2d")
                    .getImageData(0, 0, canvas.width, canvas.height).data;  // one read-back
                const at4 = (x, y) => {
                    const i = 4 * (Math.round(y * k) * canvas.width + Math.round(x * k));
                    return Array.from(img.slice(i, i + 4));
                };
                return FormationMap.drawn().map(d => ({ sysid: d.sysid, ring: d.ring,
                                                        px: at4(d.point.x + 15, d.point.y) }));
            }""")
            assert [(r["sysid"], r["ring"]) for r in rings] == [
                (1, "error"), (2, "warning"), (3, None)], rings
            def painted(px, rgb):  # that colour, give or take the ring's anti-aliasing
                close = all(abs(a - b) <= 8 for a, b in zip(px[:3], rgb, strict=True))
                return px[3] > 200 and close
            assert painted(rings[0]["px"], (0xd6, 0x27, 0x28)), rings  # the error's red
            assert painted(rings[1]["px"], (0xe6, 0xa1, 0x00)), rings  # the warning's amber
            assert rings[2]["px"][3] == 0, rings  # nothing painted where a ring would be


@pytest.mark.parametrize("content, says", [
    (b"not a tile archive at all" * 10, "not a PMTiles file"),
    (None, "tile type 1 is not raster"),
])
def test_a_bad_basemap_is_one_line_and_exit_status_2(tmp_path, content, says):
    bad = tmp_path / "bad.pmtiles"
    if content is None:  # a vector archive: the header of a real one, tile type MVT
        write_basemap(bad)
        raw = bytearray(bad.read_bytes())
        raw[99] = 1
        bad.write_bytes(bytes(raw))
    else:
        bad.write_bytes(content)
    r = subprocess.run([FGCS, "serve", "--basemap", str(bad), "--port", str(free_tcp_port()),
                        "--link", "udpin:127.0.0.1:0"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert says in r.stderr and "--basemap" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
