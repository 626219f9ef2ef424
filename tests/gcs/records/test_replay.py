"""Replay: a recorded tlog through the same pipeline reproduces the live monitor; tlogs
written by pymavlink's own tools replay; damage stops the replay where it is, and says so."""

import asyncio
import subprocess
import sys
from pathlib import Path

import pytest

from formation.config import load_config
from gcs.core.station import Station
from gcs.records.replay import Replay, TlogEnd, read_tlog
from tests import FGCS, ROOT
from tests.gcs.flights import fly

CFG = load_config(ROOT / "configs" / "delta_3.yaml")


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tlog")

    station, _ = asyncio.run(fly(CFG, 30.0, 5.0, record_dir=folder))
    return station, station.links[0].tlog.path


def replayed(path):
    station = Station(CFG, ["udpin:127.0.0.1:0"])
    replay = Replay(station, path)
    end = replay.run()
    return station, replay, end


def test_a_replay_reproduces_the_live_ground_monitor(live):
    station, path = live
    station.monitor.flush()  # fixes that arrived after the live station's last relay tick
    again, replay, end = replayed(path)
    assert end.stopped_at is None and end.frames > 3000
    assert sorted(again.vehicles) == [1, 2, 3]
    assert replay.link.stats.frames_out == 0  # nothing sent anywhere
    for sysid, tr in station.monitor.tracks.items():  # same fixes, same x_bar
        assert again.monitor.tracks[sysid].x_bar_m == pytest.approx(tr.x_bar_m, abs=1e-9)
    live_err = {e: station.monitor.tracks[e[0]].x_bar_m - station.monitor.tracks[e[1]].x_bar_m
                for e in station.edges}
    for (i, j), err in live_err.items():
        assert again.monitor.tracks[i].x_bar_m - again.monitor.tracks[j].x_bar_m == \
            pytest.approx(err, abs=1e-9)
    # the states are judged once a second, live on the wall clock and here on the tlog's:
    # the same formation sampled at slightly different instants, so the final states must
    # agree unless the gap sits right at the 1 m threshold
    if abs(max(abs(e) for e in live_err.values()) - 1.0) > 0.2:
        assert again.monitor.transitions[-1][1] == station.monitor.transitions[-1][1]
    assert again.monitor.transitions[0][1] == "capturing"


def test_a_replay_counts_the_loss_the_link_had_not_the_stations_own_frames(live):
    """The tlog holds what the station sent too: one sequence per peer (its own encoder each),
    interleaved, which read as one stream of sysid 255 showed 69-77 % loss for a lossless
    flight. Those are frames it sent, not a stream it received: only the drones' count."""
    station, path = live
    _, replay, _ = replayed(path)
    live_link = station.links[0]
    assert len(live_link.peers) == 3 and live_link.stats.loss_pct() == 0.0  # loopback
    assert replay.link.stats.loss_pct() == 0.0
    streams = replay.link.stats.streams
    assert {s for s, _ in streams} == {1, 2, 3}  # the drones' streams, all of them
    for key, tr in live_link.stats.streams.items():
        assert streams[key].received == tr.received


def test_a_tlog_written_by_mavlogdump_replays(live, tmp_path):
    _, path = live
    out = tmp_path / "mavlogdump.tlog"
    r = subprocess.run([str(Path(sys.executable).with_name("mavlogdump.py")), "--types",
                        "HEARTBEAT,GLOBAL_POSITION_INT", "-o", str(out), str(path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    again, _, end = replayed(out)
    assert end.stopped_at is None and end.frames > 1000
    assert sorted(again.vehicles) == [1, 2, 3]
    assert all(again.monitor.tracks[i].wall_s > 0 for i in (1, 2, 3))  # positions tracked


def test_a_damaged_tlog_replays_up_to_the_damage_and_says_where(live, tmp_path):
    _, path = live
    data = path.read_bytes()
    records = []  # offsets of every record
    end = TlogEnd()
    at = 0
    for _, frame in read_tlog(path, end):
        records.append(at)
        at += 8 + len(frame)
    cut = records[1000] + 8 + 5  # mid-frame: a crash while writing
    (tmp_path / "cut.tlog").write_bytes(data[:cut])
    _, _, e = replayed(tmp_path / "cut.tlog")
    assert e.frames == 1000 and e.stopped_at == records[1000]
    assert e.reason.startswith("truncated frame")
    bad = bytearray(data)
    bad[records[2000] + 8] = 0x00  # a corrupt magic byte
    (tmp_path / "bad.tlog").write_bytes(bytes(bad))
    r = subprocess.run([FGCS, "replay", str(tmp_path / "bad.tlog"), "--config",
                        str(ROOT / "configs/delta_3.yaml")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "replayed 2000 of 2000 frames" in r.stdout
    assert f"stopped at byte {records[2000]}: no MAVLink frame" in r.stdout


def _records(path):
    """[(offset, unix µs, frame)] of a tlog."""
    out, at = [], 0
    for us, frame in read_tlog(path):
        out.append((at, us, frame))
        at += 8 + len(frame)
    return out


def _write(path, records):
    path.write_bytes(b"".join(us.to_bytes(8, "big") + f for _, us, f in records))
    return path


def _fgcs(*args):
    return subprocess.run([FGCS, *args, "--config", str(ROOT / "configs/delta_3.yaml")],
                          capture_output=True, text=True, timeout=120)


def test_time_jumps_are_skipped_and_reported_never_walked(live, tmp_path):
    """A record stamped a year ahead, or a first record stamped 0, hung replay and report
    (the relay ticks walked the year at 5 Hz)."""
    _, path = live
    rec = _records(path)
    span_s = (rec[-1][1] - rec[0][1]) / 1e6
    year_us = 365 * 86_400 * 10**6
    ahead = [*rec[:500], (rec[500][0], rec[500][1] + year_us, rec[500][2]), *rec[501:]]
    zero = [(rec[0][0], 0, rec[0][2]), *rec[1:]]
    for name, records, at in (("ahead", ahead, rec[500][0]), ("zero", zero, rec[1][0])):
        tlog = _write(tmp_path / f"{name}.tlog", records)
        r = _fgcs("replay", str(tlog))
        assert r.returncode == 0, r.stderr
        assert f"damaged: 1 time jumps of over 60 s skipped, the first at byte {at}" in r.stdout
        replay = Replay(Station(CFG, []), tlog)
        replay.run()
        assert replay.now_s <= span_s + 1e-6  # replay time never leapt
        assert sorted(replay.station.vehicles) == [1, 2, 3]
        r = subprocess.run([FGCS, "report", str(tlog), "--out", str(tmp_path / f"{name}.html"),
                            "--config", str(ROOT / "configs/delta_3.yaml")],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr


def test_damage_is_counted_and_a_file_without_a_valid_frame_is_an_error(live, tmp_path):
    _, path = live
    rec = _records(path)

    def broken(frame):  # the last CRC byte flipped
        return frame[:-1] + bytes([frame[-1] ^ 0xFF])
    some = [(a, us, broken(f) if 100 <= k < 500 else f) for k, (a, us, f) in enumerate(rec)]
    r = _fgcs("replay", str(_write(tmp_path / "some.tlog", some)))
    assert r.returncode == 0, r.stderr
    assert f"damaged: 400 damaged frames (bad checksum), the first at byte {rec[100][0]}" \
        in r.stdout
    assert f"replayed {len(rec) - 400} of {len(rec)} frames" in r.stdout
    every = [(a, us, broken(f)) for a, us, f in rec[:3000]]
    files = {"all_bad": _write(tmp_path / "all_bad.tlog", every)}
    for name, data in (("empty", b""), ("seven", b"\x00" * 7), ("text", b"hello, tlog\n" * 50),
                       ("random", bytes(range(256)) * 40)):
        files[name] = tmp_path / f"{name}.tlog"
        files[name].write_bytes(data)
    for name, tlog in files.items():
        for cmd in (("replay", str(tlog)),
                    ("report", str(tlog), "--out", str(tmp_path / f"{name}.html"))):
            r = _fgcs(*cmd)
            assert r.returncode == 2, (name, cmd[0], r.returncode, r.stdout)
            assert "no valid MAVLink frame" in r.stderr, (name, cmd[0], r.stderr)
