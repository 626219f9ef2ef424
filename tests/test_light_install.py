"""The companion-computer install: `pip install formation-gcs` without the station's extra.

A fresh venv gets the light set only (numpy, scipy, pydantic, pymavlink, pymap3d, pyserial,
pyyaml); in it the web stack is absent, `fgcs serve` names the extra to install, and
`fgcs agent` flies a simulated ArduPlane (`fgcs sim swarm`, also light) and reports to a
station socket here.
"""

import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from tests import ROOT
from wire import formation_dialect as mavlink
from wire.messages import AGENT_COMPID


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def light(tmp_path_factory):
    base = tmp_path_factory.mktemp("light")
    src = base / "src"  # a copy: pip builds in the tree, and a stale build/ would be packaged
    skip = shutil.ignore_patterns(".venv", ".git", "build", "*.egg-info", "__pycache__")
    top = {"records", "test-artifacts", "figures"}  # output folders at the root only

    def ignore(folder, names):
        return set(skip(folder, names)) | (top & set(names) if Path(folder) == ROOT else set())
    shutil.copytree(ROOT, src, ignore=ignore)
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    r = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet",
                        str(src)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return venv / "bin"


def test_the_light_install_has_no_web_stack_and_says_which_extra_serves(light, tmp_path):
    for module in ("fastapi", "uvicorn", "viser", "matplotlib"):
        r = subprocess.run([str(light / "python"), "-c", f"import {module}"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode != 0 and "ModuleNotFoundError" in r.stderr, module
    r = subprocess.run([str(light / "fgcs"), "serve", "--config",
                        str(ROOT / "configs" / "arduplane_3.yaml")], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert "pip install 'formation-gcs[station]'" in r.stderr and "fastapi" in r.stderr


def test_the_light_install_flies_fgcs_agent_against_a_simulated_arduplane(light, tmp_path):
    cfg = yaml.safe_load((ROOT / "configs" / "arduplane_3.yaml").read_text())
    autopilot = f"udpin:127.0.0.1:{_free_udp_port()}"
    cfg["drones"][0]["autopilot"]["url"] = autopilot  # where plane 1 sends, as SITL's --out
    path = tmp_path / "plane.yaml"
    path.write_text(yaml.safe_dump(cfg))
    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    station.settimeout(0.5)
    port = station.getsockname()[1]
    agent = subprocess.Popen([str(light / "fgcs"), "agent", "--config", str(path), "--sysid",
                              "1", "--autopilot", autopilot, "--station",
                              f"udpout:127.0.0.1:{port}", "--duration", "12"], cwd=tmp_path,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    swarm = subprocess.Popen([str(light / "fgcs"), "sim", "swarm", str(path), "--drones", "1",
                              "--gcs", "udp:127.0.0.1:9", "--speedup", "2", "--duration",
                              "24"], cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    seen: dict[tuple[int, str], list] = {}
    end = time.monotonic() + 11.0
    try:
        while time.monotonic() < end:
            try:
                data = station.recv(65536)
            except TimeoutError:
                continue
            for m in parser.parse_buffer(data) or []:
                seen.setdefault((m.get_srcComponent(), m.get_type()), []).append(m)
    finally:
        out, err = agent.communicate(timeout=30)
        swarm.communicate(timeout=60)
        station.close()
    assert agent.returncode == 0, err
    assert "agent for drone 1: autopilot " + autopilot in out
    # the plane's own telemetry, passed on by the agent, and the agent's formation status
    fixes = seen.get((1, "GLOBAL_POSITION_INT"), [])
    assert len(fixes) > 20, sorted(seen)
    statuses = seen.get((AGENT_COMPID, "FORMATION_STATUS"), [])
    assert len(statuses) > 5, sorted(seen)
    assert statuses[-1].x > statuses[0].x + 50.0  # its path parameter: the plane flies on
