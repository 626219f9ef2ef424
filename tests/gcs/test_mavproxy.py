"""MAVProxy (PyPI) as a stock ground station against ours, over real UDP: it sees every vehicle
on a forward, lists and sets a FORM_* parameter of a drone's formation component, and signs
with a passphrase as the station does (unsigned and wrong-key frames refused, and counted).

MAVProxy runs as a subprocess driven through its console (stdin); every wait is for what it
prints, never a fixed sleep."""

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests import ROOT
from tests.gcs.test_station_cli import free_udp_port

BIN = Path(sys.executable).parent
FGCS, MAVPROXY = str(BIN / "fgcs"), str(BIN / "mavproxy.py")
DELTA = str(ROOT / "configs" / "delta_3.yaml")
pytestmark = pytest.mark.skipif(not Path(MAVPROXY).exists() and not shutil.which("mavproxy.py"),
                                reason="MAVProxy is in the test extras")


class Console:
    """A process whose output (stdout and stderr) is read as it comes, to wait on."""

    def __init__(self, argv: list[str], tmp_path) -> None:
        self.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, cwd=tmp_path,
                                     env={**os.environ, "HOME": str(tmp_path)})
        self.out = ""
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while chunk := os.read(self.proc.stdout.fileno(), 4096):
            with self._lock:
                self.out += chunk.decode(errors="replace")

    def send(self, command: str) -> int:
        """Type a command; returns where the output stood, for ``expect(since=...)``."""
        with self._lock:
            mark = len(self.out)
        self.proc.stdin.write((command + "\n").encode())
        self.proc.stdin.flush()
        return mark

    def expect(self, pattern: str, timeout_s: float = 40.0, since: int = 0) -> re.Match:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self._lock:
                m = re.search(pattern, self.out[since:])
            if m:
                return m
            time.sleep(0.05)
        raise AssertionError(f"{self.proc.args[0]} never printed {pattern!r}; it printed:\n"
                             f"{self.out}")

    def ask_until(self, command: str, pattern: str, timeout_s: float = 40.0) -> re.Match:
        """Type ``command`` once a second until its answer matches (a set is acknowledged
        asynchronously: MAVProxy shows the value it has until the PARAM_VALUE arrives)."""
        end = time.monotonic() + timeout_s
        while True:
            mark = self.send(command)
            try:
                return self.expect(pattern, min(1.0, max(end - time.monotonic(), 0.1)), mark)
            except AssertionError:
                if time.monotonic() > end:
                    raise

    def close(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(OSError):
                self.send("exit")
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


class MavProxy(Console):
    def __init__(self, master: str, tmp_path, *args: str) -> None:
        super().__init__([MAVPROXY, f"--master={master}", "--no-state", "--source-system=254",
                          *args], tmp_path)


def _process(*args, tmp_path):
    return subprocess.Popen([FGCS, *args], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _stop(proc) -> tuple[str, str]:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=30)


def test_mavproxy_lists_and_sets_a_form_parameter_of_the_formation_component(tmp_path):
    port = free_udp_port()
    mp = MavProxy(f"udpin:127.0.0.1:{port}", tmp_path, "--default-modules=param")
    swarm = _process("sim", "swarm", DELTA, "--drones", "2", "--gcs", f"udp:127.0.0.1:{port}",
                     "--duration", "600", tmp_path=tmp_path)
    try:
        mp.expect(r"Detected vehicle 2:191")  # the component's own heartbeat announces it
        mark = mp.send("vehicle 2:191")
        mp.expect(r"Received (1[6-9]|[2-9]\d) parameters", since=mark)
        mark = mp.send("param show FORM_SLOPE")
        mp.expect(r"FORM_SLOPE\s+0\.1\d*", since=mark)
        mp.send("param set FORM_SLOPE 0.05")
        mp.ask_until("param show FORM_SLOPE", r"FORM_SLOPE\s+0\.05")
        mark = mp.send("param set FORM_SLOPE -1")  # refused by the agent, as a config would be
        mp.expect(r"FORM_SLOPE: .*slope_mps_per_m", since=mark)  # its STATUSTEXT, shown
        mp.ask_until("param show FORM_SLOPE", r"FORM_SLOPE\s+0\.05")  # unchanged
    finally:
        mp.close()
        _stop(swarm)


def _forwarded_flight(tmp_path, control: bool):
    link, out = free_udp_port(), free_udp_port()
    mp = MavProxy(f"udpin:127.0.0.1:{out}", tmp_path, "--default-modules=link,param")
    option = "?control=1" if control else ""
    station = Console([FGCS, "--log-level", "info", "station", "--config", DELTA, "--link",
                       f"udpin:127.0.0.1:{link}", "--forward",
                       f"udpout:127.0.0.1:{out}{option}", "--record-dir", "none"], tmp_path)
    swarm = _process("sim", "swarm", DELTA, "--gcs", f"udp:127.0.0.1:{link}", "--duration",
                     "600", tmp_path=tmp_path)
    return mp, station, swarm


def _end(mp, station, swarm):
    mp.close()
    _stop(swarm)
    station.proc.send_signal(signal.SIGINT)
    station.proc.wait(timeout=30)
    assert station.proc.returncode == 0, station.out


def test_mavproxy_sees_every_vehicle_on_a_watch_only_forward_and_cannot_command(tmp_path):
    mp, station, swarm = _forwarded_flight(tmp_path, control=False)
    try:
        for sysid in (1, 2, 3):
            mp.expect(rf"Detected vehicle {sysid}:1 ")
        mp.expect(r"Detected vehicle 2:191")
        mark = mp.send("vehicle 2:191")  # asks for its parameters: not passed on
        time.sleep(3.0)  # a window to see that nothing comes back
        assert not re.search(r"Received \d+ parameters", mp.out[mark:]), mp.out[mark:]
    finally:
        _end(mp, station, swarm)
    assert "forwarding to udpout:127.0.0.1" in station.out
    assert "forward_command" not in station.out


def test_a_forward_with_control_passes_mavproxys_parameter_sets_to_the_drone(tmp_path):
    mp, station, swarm = _forwarded_flight(tmp_path, control=True)
    try:
        mp.expect(r"Detected vehicle 2:191")
        mark = mp.send("vehicle 2:191")
        mp.expect(r"Received (1[6-9]|[2-9]\d) parameters", since=mark)  # through the station
        mp.send("param set FORM_SLOPE 0.05")
        mp.ask_until("param show FORM_SLOPE", r"FORM_SLOPE\s+0\.05")
        station.expect(r"forward_command: udpout:127\.0\.0\.1:\d+ -> drone 2: "
                       r"PARAM_SET FORM_SLOPE=0\.05")
    finally:
        _end(mp, station, swarm)


def test_mavproxy_signs_from_a_passphrase_and_its_other_frames_are_refused(tmp_path):
    port = free_udp_port()
    keyfile = tmp_path / "key"
    keyfile.write_text("fieldday2026\n")  # MAVProxy takes the passphrase as one word
    station = Console([FGCS, "--log-level", "info", "station", "--config", DELTA, "--link",
                       f"udpin:127.0.0.1:{port}?signing={keyfile}", "--record-dir", "none"],
                      tmp_path)
    mp = MavProxy(f"udpout:127.0.0.1:{port}", tmp_path, "--default-modules=signing,link")
    try:
        station.expect(r"station listening on")
        station.expect(r"refused \(\d+ unsigned\)|refused \(unsigned\)")  # before any key
        mp.send("signing setup notthekey")  # signed with the wrong key: refused as forged
        station.expect(r"\d+ bad signature")
        mark = mp.send("signing setup fieldday2026")  # sha256 of the passphrase, as ours
        mp.expect(r"Setup signing key", since=mark)
        station.expect(r"ground station 254:\d+ on udpin")  # its signed frames: a peer
        # it hears the station's signed heartbeat, and refuses nothing of it
        mp.ask_until("link", r"link 1 OK \([1-9]\d* packets.*unsigned 0 reject 0")
    finally:
        mp.close()
        station.proc.send_signal(signal.SIGINT)
        station.proc.wait(timeout=30)
    assert station.proc.returncode == 0, station.out
    assert re.search(r"forged or replayed frames on link udpin:127\.0\.0\.1:\d+ from "
                     r"127\.0\.0\.1:\d+: \d+ refused", station.out), station.out


def test_mavproxy_with_default_settings_gets_the_autopilots_own_parameters(tmp_path):
    """MAVProxy fetches the autopilot's (component 1) parameters on its own, trying FTP first
    with its ftp module: the NAK makes it fall back to the parameter protocol at once."""
    port = free_udp_port()
    mp = MavProxy(f"udpin:127.0.0.1:{port}", tmp_path, "--default-modules=param,ftp")
    swarm = _process("sim", "swarm", DELTA, "--drones", "2", "--gcs", f"udp:127.0.0.1:{port}",
                     "--duration", "600", tmp_path=tmp_path)
    try:
        mp.expect(r"Received 3 parameters", since=mp.expect(r"Detected vehicle 2:1 ").end())
        mp.ask_until("param show SYSID_THISMAV", r"SYSID_THISMAV\s+2\.0")
    finally:
        mp.close()
        _stop(swarm)
