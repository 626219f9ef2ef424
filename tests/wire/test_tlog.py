"""tlogs the station writes are read back by pymavlink's own mavutil, with their timestamps."""

import asyncio
import os
import struct

import pytest

os.environ.setdefault("MAVLINK20", "1")  # before mavutil: its MAVLink 2 parser
from pymavlink import mavutil

from formation.config import load_config
from tests import CONFIGS
from tests.gcs.flights import fly
from wire import formation_dialect as mavlink
from wire.codec import Codec
from wire.tlog import TlogWriter, tlog_name


def _heartbeat(codec):
    return codec.encode(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3))


def test_mavutil_reads_frames_and_timestamps(tmp_path):
    path = tmp_path / "a.tlog"
    w = TlogWriter(path)
    c = Codec(7, 1)
    t0 = 1_765_000_000.25
    for k in range(5):
        w.write(_heartbeat(c), t0 + k)
        pos = mavlink.MAVLink_global_position_int_message(k, 371773000, -35986000, 720000, 0,
                                                          0, 0, 0, 0)
        w.write(c.encode(pos), t0 + k + 0.5)
    w.close()
    log = mavutil.mavlink_connection(str(path))
    got = []
    while (m := log.recv_match(type=["HEARTBEAT", "GLOBAL_POSITION_INT"])) is not None:
        got.append((m.get_type(), m.get_srcSystem(), round(m._timestamp, 3)))
    assert got[:3] == [("HEARTBEAT", 7, round(t0, 3)), ("GLOBAL_POSITION_INT", 7,
                       round(t0 + 0.5, 3)), ("HEARTBEAT", 7, round(t0 + 1, 3))]
    log.close()
    assert len(got) == 10
    raw = path.read_bytes()
    assert struct.unpack(">Q", raw[:8])[0] == int(t0 * 1e6) and raw[8] == 0xFD


def test_a_run_never_overwrites_a_tlog(tmp_path):
    TlogWriter(tmp_path / "x.tlog").close()
    with pytest.raises(FileExistsError):
        TlogWriter(tmp_path / "x.tlog")
    assert tlog_name(0.0, "udpin:127.0.0.1:14550") == "19700101T000000Z_udpin_127.0.0.1_14550.tlog"


def test_station_records_what_it_receives_and_sends(tmp_path):
    cfg = load_config(CONFIGS / "delta_3.yaml")

    station, _ = asyncio.run(fly(cfg, 10.0, 5.0, record_dir=tmp_path))
    (path,) = tmp_path.glob("*.tlog")
    assert path == station.links[0].tlog.path and path.name.endswith(".tlog")
    log = mavutil.mavlink_connection(str(path))
    seen = {}
    while (m := log.recv_match(type=["HEARTBEAT", "GLOBAL_POSITION_INT"])) is not None:
        seen.setdefault((m.get_type(), m.get_srcSystem()), 0)
        seen[(m.get_type(), m.get_srcSystem())] += 1
    log.close()
    for sysid in (1, 2, 3):
        assert seen[("GLOBAL_POSITION_INT", sysid)] >= 90  # 10 Hz for 10 s of drone time
        assert seen[("HEARTBEAT", sysid)] >= 9
    assert seen.get(("HEARTBEAT", 255), 0) >= 1  # the station's own, as sent
    assert station.links[0].tlog.frames > 1000
