"""Stock ArduPlanes on the dashboard in a real browser: `fgcs serve` hosting their agents,
`fgcs sim swarm` flying them; autopilot, mode, armed and control columns, an engage refused
with its reason, Set mode GUIDED, then an engage the agents take."""

import subprocess

import pytest
import yaml

from tests import FGCS, free_tcp_port
from tests.gcs.test_station_cli import free_udp_port
from tests.web.browser import (
    ARTIFACTS,
    ROOT,
    needs_chromium,
    opened,
    wait_until_up,
)

pytestmark = needs_chromium
TOKEN = "stock-browser-token"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    cfg = yaml.safe_load((ROOT / "configs" / "arduplane_3.yaml").read_text())
    udp = free_udp_port()
    for d in cfg["drones"]:
        d["autopilot"]["url"] = f"udpin:127.0.0.1:{free_udp_port()}"
    path = tmp_path_factory.mktemp("stock") / "planes.yaml"
    path.write_text(yaml.safe_dump(cfg))
    port = free_tcp_port()
    proc = subprocess.Popen([FGCS, "serve", "--config", str(path), "--link",
                             f"udpin:127.0.0.1:{udp}", "--port", str(port), "--token", TOKEN,
                             "--record-dir", "none"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    base = f"http://127.0.0.1:{port}"
    wait_until_up(proc, base)
    swarm = subprocess.Popen([FGCS, "sim", "swarm", str(path), "--gcs", f"udp:127.0.0.1:{udp}",
                              "--speedup", "2", "--duration", "600"], cwd=ROOT,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    yield base
    swarm.terminate()
    swarm.wait(timeout=20)
    proc.terminate()
    proc.wait(timeout=20)


def test_stock_planes_show_their_autopilot_and_engage_only_in_guided(server):
    with opened(f"{server}/?token={TOKEN}") as page:
        page.wait_for_selector("#fleet tbody tr:nth-child(3) td[data-mode='FLY_BY_WIRE_A']",
                               timeout=20_000)
        # the autopilot's heartbeat (mode) comes first, the agent's status (who flies) after:
        # under stress-ng drone 1's row still read "no status" when drone 3's mode showed
        page.wait_for_function("""() => {
            const tds = [...document.querySelectorAll('#fleet td[data-control]')];
            return tds.length === 3 && tds.every(td => td.dataset.control !== '');
        }""", timeout=20_000)
        row = page.locator("#fleet tbody tr[data-sysid='1']").inner_text()
        assert "ArduPilot" in row and "autopilot" in row and "disarmed" not in row

        page.click("#engage")
        page.wait_for_selector("#command-results span.bad", timeout=10_000)
        text = page.locator("#command-results").inner_text()
        assert ("1: refused (MAV_RESULT_DENIED: engage refused: mode FLY_BY_WIRE_A, not "
                "GUIDED)") in text
        page.screenshot(path=str(ARTIFACTS / "stock_1_refused.png"), full_page=True)

        page.select_option("#ap-mode", "GUIDED")
        page.click("#set-mode")
        page.wait_for_function("""() => [...document.querySelectorAll('#fleet td[data-mode]')]
            .every(td => td.dataset.mode === 'GUIDED')""", timeout=10_000)
        page.click("#engage")
        page.wait_for_function("""() => [...document.querySelectorAll('#fleet td[data-control]')]
            .every(td => td.dataset.control === 'true')""", timeout=10_000)
        assert page.locator("#command-results span.ok").count() == 3
        page.screenshot(path=str(ARTIFACTS / "stock_2_in_control.png"), full_page=True)
