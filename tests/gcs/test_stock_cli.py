"""Stock autopilots from the command line: `fgcs station` hosting the agents of a config's
ArduPlanes, `fgcs sim swarm` flying them, and `fgcs agent`'s refusals of bad arguments."""

import signal
import subprocess
import time

import yaml

from tests import FGCS, ROOT
from tests.gcs.test_station_cli import free_udp_port


def test_the_station_hosts_the_agents_and_sees_the_stock_planes(tmp_path):
    cfg = yaml.safe_load((ROOT / "configs" / "arduplane_3.yaml").read_text())
    port = free_udp_port()
    cfg["station"]["links"] = [f"udpin:127.0.0.1:{port}"]
    for d in cfg["drones"]:
        d["autopilot"]["url"] = f"udpin:127.0.0.1:{free_udp_port()}"
    path = tmp_path / "planes.yaml"
    path.write_text(yaml.safe_dump(cfg))
    station = subprocess.Popen([FGCS, "station", "--config", str(path), "--record-dir", "none"],
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    try:
        time.sleep(1.5)
        swarm = subprocess.run([FGCS, "sim", "swarm", str(path), "--gcs",
                                f"udp:127.0.0.1:{port}", "--speedup", "4", "--duration", "20"],
                               cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert swarm.returncode == 0, swarm.stderr
    finally:
        station.send_signal(signal.SIGINT)
        out, err = station.communicate(timeout=20)
    assert station.returncode == 0, err
    for d in cfg["drones"]:
        assert f"agent for drone {d['id']}: autopilot {d['autopilot']['url']}, attitude " \
               "mapping" in out
    assert "drones 3/3" in out  # the planes' telemetry reached the station through the agents


def test_fgcs_agent_names_a_bad_argument_and_exits_2():
    cfg = str(ROOT / "configs" / "arduplane_3.yaml")
    for args, what in ((["--autopilot", "udpin:nowhere", "--station", "udpout:127.0.0.1:14550",
                         "--sysid", "1"], "--autopilot"),
                       (["--autopilot", "udpin:127.0.0.1:14601", "--station",
                         "udpout:127.0.0.1:14550", "--sysid", "9"], "9 is not a drone")):
        r = subprocess.run([FGCS, "agent", "--config", cfg, *args], capture_output=True,
                           text=True, timeout=30)
        assert r.returncode == 2 and what in r.stderr, r.stderr
