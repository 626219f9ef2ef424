"""`fgcs station` and `fgcs sim swarm` as processes on loopback: status lines, clean stops."""

import os
import signal
import socket
import subprocess
import threading
import time

import pytest

from tests import FGCS, ROOT, free_tcp_port


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_station_and_swarm_processes_converge_and_stop_cleanly(tmp_path):
    port = free_udp_port()
    station = subprocess.Popen([FGCS, "station", "--config", "configs/default_8.yaml",
                                "--link", f"udpin:127.0.0.1:{port}", "--record-dir",
                                str(tmp_path)], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []  # read as they come: mixing readline and communicate loses lines

    def read():
        for line in station.stdout:
            lines.append(line.rstrip("\n"))
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        end = time.monotonic() + 30.0
        while not lines and time.monotonic() < end:  # its link is open once it says so
            time.sleep(0.02)
        assert lines and lines[0].startswith(
            f"station listening on udpin:127.0.0.1:{port} for default_8"), lines
        swarm = subprocess.run([FGCS, "sim", "swarm", "configs/default_8.yaml", "--gcs",
                                f"udp:127.0.0.1:{port}", "--speedup", "2", "--duration", "70",
                                "--processes", "2"], cwd=ROOT, capture_output=True, text=True,
                               timeout=120)
        assert swarm.returncode == 0, swarm.stderr
        assert "swarm done: 8 drones flew 70 s" in swarm.stdout
        time.sleep(1.2)
    finally:
        station.send_signal(signal.SIGINT)
        station.wait(timeout=20)
        reader.join(timeout=10)
        err = station.stderr.read()
    assert station.returncode == 0, err
    out = "\n".join(lines)
    (tlog,) = tmp_path.glob("*.tlog")
    assert lines[1] == f"recording {tlog}" and tlog.stat().st_size > 100_000  # flushed on stop
    assert lines[-1] == "station stopped"
    assert any("drones 8/8" in ln and "converged" in ln for ln in lines), out
    assert any("clock x2.0" in ln for ln in lines)  # follows the drones' clocks. At 2x: the
    # swarm's two processes and the station need ~1.45 cores at 3x (unloaded, 2026-12-23), more
    # than they get beside `stress-ng --cpu 2` (~1.2), and fell behind there (clock x2.86):
    # the drones' clocks then slow unevenly and the formation hunts (gaps of 5-15 m)


@pytest.mark.parametrize(("args", "words"), [
    (["station", "--config", "configs/delta_3.yaml", "--link", "serial:/dev/ttyUSB0:1234"],
     "baud '1234' is not one of"),
    (["station", "--config", "configs/delta_3.yaml", "--link", "udpin:127.0.0.1:0?los=0.1"],
     "unknown option 'los'"),
    (["station", "--config", "configs/delta_3.yaml", "--link", "udpin:127.0.0.1:0?loss=2"],
     "faults.loss: 2.0 is not a probability"),
    (["station", "--config", "configs/delta_3.yaml", "--link",
      "udpin:127.0.0.1:0?signing=/nonexistent/key"], "signing key file /nonexistent/key does"),
    (["station", "--config", "configs/delta_3.yaml", "--link", "udpin:127.0.0.1:14999",
      "--link", "udp:127.0.0.1:14999"], "is given twice"),
    (["station", "--config", "configs/delta_3.yaml", "--link", "udpin:127.0.0.1:99999"],
     "port '99999' is not a number in 0..65535"),
    (["station", "--config", "configs/delta_3.yaml", "--forward",
      "udpout:127.0.0.1:14551?control=yes"], "option control='yes' must be 0 or 1"),
    (["sim", "swarm", "configs/delta_3.yaml", "--drones", "3-1"], "not within 1..250, low to"),
    (["sim", "swarm", "configs/delta_3.yaml", "--drones", "40-42"], "none of [40, 41, 42]"),
    (["sim", "swarm", "configs/delta_3.yaml", "--gcs", "bogus"], "expected one of"),
])
def test_bad_arguments_are_refused_before_anything_starts(args, words):
    r = subprocess.run([FGCS, *args], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and words in r.stderr, r.stderr


def test_bad_links_in_the_config_are_named_by_their_field(tmp_path):
    text = (ROOT / "configs/delta_3.yaml").read_text()
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text + "\nstation:\n  links: [\"udpin:127.0.0.1:0\", \"tcp:nowhere\"]\n"
                   "  forwards: [\"udpout:127.0.0.1:1?jitter_ms=-5\"]\n")
    r = subprocess.run([FGCS, "station", "--config", str(cfg)], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2
    assert "station.links[1]: link 'tcp:nowhere': expected tcp:HOST:PORT" in r.stderr
    assert "station.forwards[0]: link udpout:127.0.0.1:1: option jitter_ms='-5' must be >= 0" \
        in r.stderr


def test_events_and_errors_are_logged_to_stderr_at_the_level_asked(tmp_path):
    from wire import formation_dialect as mavlink
    from wire.codec import Codec

    port = free_udp_port()
    station = subprocess.Popen([FGCS, "--log-level", "info", "station", "--config",
                                str(ROOT / "configs" / "delta_3.yaml"), "--link",
                                f"udpin:127.0.0.1:{port}", "--record-dir", "none"],
                               cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    try:
        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING,
                                               mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3)
        first = station.stdout.readline()  # the link is open once it says so
        assert "station listening on" in first, first
        tx = Codec(42, 1)  # not a drone of delta_3
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(5):
                s.sendto(tx.encode(hb), ("127.0.0.1", port))
                time.sleep(0.2)
        time.sleep(0.5)
    finally:
        station.send_signal(signal.SIGINT)
        out, err = station.communicate(timeout=20)
    assert station.returncode == 0, err
    assert "WARNING gcs.core.fleet: unknown_drone: sysid 42" in err
    assert "WARNING" not in out  # stdout keeps its status lines only


def test_serve_says_in_one_line_that_a_port_is_taken_before_printing_its_url(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        r = subprocess.run([FGCS, "serve", "--config", str(ROOT / "configs" / "delta_3.yaml"),
                            "--link", f"udpin:127.0.0.1:{port}", "--port", "0",
                            "--record-dir", "none"], cwd=tmp_path, capture_output=True,
                           text=True, timeout=60)
    assert r.returncode == 2 and "dashboard:" not in r.stdout
    assert r.stderr.strip().splitlines()[-1].startswith("  --link:") or "--link" in r.stderr
    assert f"127.0.0.1:{port} cannot be opened" in r.stderr and "Traceback" not in r.stderr
    assert "--link udpin:127.0.0.1:PORT" in r.stderr


def test_usage_errors_name_the_argument_not_a_formation_config(tmp_path):
    r = subprocess.run([FGCS, "export", "99", "--db", str(tmp_path / "none.sqlite")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "invalid formation config" not in r.stderr
    assert r.stderr.startswith("error: --db: ") and "no such session database" in r.stderr


def test_demo_prints_the_station_status_line_a_second(tmp_path):
    """As `fgcs station` does: the operator sees the drones come in and the formation converge
    in the terminal too (--quiet turns them off). Ctrl-C (to the terminal's process group:
    the demo's swarm too) stops both cleanly: exit 0, no traceback, no ResourceWarning (the
    swarm's stderr was an unread pipe, left unclosed)."""
    port = free_tcp_port()
    demo = subprocess.Popen([FGCS, "demo", "--port", str(port), "--speedup", "4",
                             "--sweep-dir", "none"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines = []
    try:
        deadline = time.monotonic() + 90
        while not any("drones 8/8" in ln for ln in lines):
            assert time.monotonic() < deadline and demo.poll() is None, (lines, demo.poll())
            lines.append(demo.stdout.readline().strip())
        os.killpg(demo.pid, signal.SIGINT)
        _, err = demo.communicate(timeout=30)
    finally:
        if demo.poll() is None:
            os.killpg(demo.pid, signal.SIGKILL)
            demo.wait(timeout=20)
    assert demo.returncode == 0, err
    assert "Traceback" not in err and "unclosed" not in err, err
    assert lines[0].startswith(f"dashboard: http://127.0.0.1:{port}/?token=")
    status = [ln for ln in lines if ln.startswith("t ")]
    assert status and all(" s  drones " in ln and " max gap " in ln and " relayed " in ln
                          for ln in status), status
