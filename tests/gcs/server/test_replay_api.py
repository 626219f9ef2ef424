"""Replay in the web app: a recorded session shown by every view with pause, seek and speed,
the live fleet untouchable meanwhile, and uploads of other tools' tlogs."""

import asyncio
import json
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from formation.config import load_config
from gcs.records.replay import frame_length, read_tlog
from gcs.records.store import session_sources
from gcs.server.app import create_app
from gcs.server.settings import Settings
from tests import CONFIGS
from tests.gcs.flights import fly
from wire.formation_dialect import MAVLink

DELTA = CONFIGS / "delta_3.yaml"
TOKEN, READ = "write-token-for-tests", "read-token-for-tests"
W = {"Authorization": f"Bearer {TOKEN}"}
R = {"Authorization": f"Bearer {READ}"}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 30 s flight of delta_3 at 5x (6 s of wall time, the tlog's clock, or more on a busy
    machine) recorded as session 1 (tlog + store): its directory, its station and the flight's
    wall time [s]."""
    d = tmp_path_factory.mktemp("records")
    station, swarm = asyncio.run(fly(load_config(DELTA), 30.0, 5.0, record_dir=d,
                                     db_path=d / "sessions.sqlite"))
    return d, station, station.ended_s - swarm.started_wall_s


def boot_ms_at(tlogs, t_s: float) -> dict[int, int]:
    """Each drone's last FORMATION_STATUS time_boot_ms recorded by replay time ``t_s`` [s]
    (from the first frame of all), read from the tlogs themselves: a loaded machine flies
    unevenly, so the flight's mean pace does not say where a seek should land."""
    frames = sorted((us, frame) for path in tlogs for us, frame in read_tlog(path))
    mav, t0, got = MAVLink(None), frames[0][0], {}
    for us, frame in frames:
        if (us - t0) / 1e6 > t_s:
            break
        m = mav.parse_char(frame)
        if m is not None and m.get_type() == "FORMATION_STATUS":
            got[m.get_srcSystem()] = m.time_boot_ms
    return got


def app_on(record_dir):
    return create_app(Settings(config_path=DELTA, links=["udpin:127.0.0.1:0"], token=TOKEN,
                               read_token=READ, record_dir=record_dir, viser=False))


def wait_for(cond, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, "condition not met in time"
        time.sleep(0.05)


def test_a_session_replays_in_every_view_with_pause_seek_and_speed(recorded):
    d, live, wall_s = recorded
    with TestClient(app_on(d)) as c:
        assert c.get("/api/replay", headers=R).json() == {"active": False}
        # this app's own session (2) is being recorded: once its links are filed (the store's
        # writer thread), its tlog is on disk, and still it is neither listed nor replayable
        own = c.app.state.station.recorder
        wait_for(lambda: session_sources(own.path, own.session_id)[0])
        src = c.get("/api/replay/sources", headers=R).json()
        assert [s["id"] for s in src["sessions"]] == [1] and src["sessions"][0]["tlogs"]
        r = c.post("/api/replay", json={"session_id": own.session_id}, headers=W)
        assert r.status_code == 409 and "being recorded" in r.json()["detail"], r.text
        assert c.post("/api/replay", json={"session_id": 1}, headers=R).status_code == 403
        r = c.post("/api/replay", json={"session_id": 1, "speed": 50}, headers=W)
        assert r.status_code == 201, r.text
        st = r.json()
        assert st["active"] and st["source"] == "session 1" \
            and wall_s - 1.0 < st["duration_s"] < wall_s + 0.5

        # every view reads the replay: the live station has no drone, the views have three
        wait_for(lambda: len(c.get("/api/vehicles", headers=R).json()) == 3)
        assert c.app.state.station.vehicles == {}
        wait_for(lambda: c.get("/api/replay", headers=R).json()["finished"], 10.0)
        player = c.app.state.player
        assert all(link.stats.frames_out == 0 for link in player.replay.links)  # sent nothing
        # at the end it shows what the live monitor saw at the end of the flight
        got = {v["sysid"]: v["status"]["x_bar_m"] for v in
               c.get("/api/vehicles", headers=R).json()}
        want = {i: v.status.x_bar_m for i, v in live.vehicles.items()}
        assert got == pytest.approx(want, abs=1e-3)
        state = json.loads(c.app.state.hub.state(c.app.state))
        assert state["replay"]["source"] == "session 1" and state["revision"] == "replay"
        assert state["t_unix_s"] == pytest.approx(player.replay.t0_unix_s + player.now_s)

        # seek back (rebuilt from the start) and forward; each seek is a new epoch
        r = r_first = c.put("/api/replay", json={"seek_s": 1.0, "paused": True},
                            headers=W).json()
        assert 0.9 <= r["t_s"] <= 1.0 and r["epoch"] == 1 and r["paused"]
        boot = {v["sysid"]: v["status"]["time_boot_ms"] for v in
                c.get("/api/vehicles", headers=R).json()}
        r = c.put("/api/replay", json={"seek_s": 4.0}, headers=W).json()
        assert 3.9 <= r["t_s"] <= 4.0 and r["epoch"] == 2
        later = {v["sysid"]: v["status"]["time_boot_ms"] for v in
                 c.get("/api/vehicles", headers=R).json()}
        tlogs = player.replay.paths  # each view shows the statuses recorded by then
        assert boot == boot_ms_at(tlogs, r_first["t_s"]) and later == boot_ms_at(tlogs, r["t_s"])
        assert all(later[i] > boot[i] for i in boot)
        time.sleep(0.3)  # paused: time stands still
        assert c.get("/api/replay", headers=R).json()["t_s"] == r["t_s"]
        c.put("/api/replay", json={"seek_s": 1.0}, headers=W)
        wall0 = time.monotonic()
        r = c.put("/api/replay", json={"paused": False, "speed": 4}, headers=W).json()
        time.sleep(0.5)
        t = c.get("/api/replay", headers=R).json()["t_s"]
        elapsed_s = time.monotonic() - wall0  # 0.5 s, or more if this process waited for a core
        assert r["t_s"] + 1.0 < t <= r["t_s"] + 4.0 * elapsed_s + 0.2  # 4x
        bad = c.put("/api/replay", json={"speed": 60}, headers=W)
        assert bad.status_code == 422 and "speed" in bad.text

        # nothing acts on the live fleet while a replay is shown
        for method, path, body in (("post", "/api/commands/engage", {"engage": True}),
                                   ("put", "/api/formation/edges",
                                    {"edges": [[1, 2]], "apply": True}),
                                   ("post", "/api/links", {"url": "udpin:127.0.0.1:0"}),
                                   ("post", "/api/swarm", {})):
            r = getattr(c, method)(path, json=body, headers=W)
            assert r.status_code == 409 and "showing a replay of session 1" in r.text, path
        assert c.post("/api/commands/engage", json={"engage": True}, headers=R).status_code \
            == 403

        r = c.delete("/api/replay", headers=W)
        assert r.status_code == 200 and r.json() == {"active": False}
        assert c.get("/api/vehicles", headers=R).json() == []
        assert c.delete("/api/replay", headers=W).status_code == 409
        kinds = [e["kind"] for e in c.get("/api/events", headers=R).json()["events"]]
        assert kinds.count("replay") == 2


def test_an_uploaded_tlog_replays_and_a_damaged_one_says_where_it_stopped(recorded):
    d, live, _ = recorded
    raw = Path(live.links[0].tlog.path).read_bytes()
    with TestClient(app_on(d)) as c:
        up = c.post("/api/replay/upload", files={"file": ("qgc-flight.tlog", raw)}, headers=W)
        assert up.status_code == 201 and up.json() == {"upload": "qgc-flight.tlog",
                                                       "bytes": len(raw)}
        at = 0  # the record starting past two thirds of the file
        while at < len(raw) * 2 // 3:
            at += 8 + frame_length(raw, at + 8)
        cut = raw[: at + 8 + 5]  # a crash 5 bytes into that record's frame
        c.post("/api/replay/upload", files={"file": ("cut.tlog", cut)}, headers=W)
        assert c.get("/api/replay/sources", headers=R).json()["uploads"] == \
            ["cut.tlog", "qgc-flight.tlog"]
        for name in ("evil name.sh", "notes.txt"):
            r = c.post("/api/replay/upload", files={"file": (name, b"x")}, headers=W)
            assert r.status_code == 422 and "tlog" in r.text
        assert c.post("/api/replay", json={"upload": "../sessions.sqlite"},
                      headers=W).status_code == 422
        assert c.post("/api/replay", json={"upload": "nope.tlog"}, headers=W).status_code == 404
        assert c.post("/api/replay", json={}, headers=W).status_code == 422

        r = c.post("/api/replay", json={"upload": "cut.tlog", "speed": 50}, headers=W)
        assert r.status_code == 201
        wait_for(lambda: c.get("/api/replay", headers=R).json()["finished"])
        st = c.get("/api/replay", headers=R).json()
        assert st["stopped_at"] is not None and "truncated frame" in st["stop_reason"]
        assert st["stopped_at"] == at and st["t_s"] > 3.0
        r = c.post("/api/replay", json={"upload": "qgc-flight.tlog", "paused": True},
                   headers=W)  # a new replay replaces the one shown
        assert r.status_code == 201 and r.json()["source"] == "qgc-flight.tlog"


def test_a_file_without_a_flight_is_refused_and_a_leap_in_time_cannot_hang_the_server(
        recorded):
    d, live, _ = recorded
    raw = Path(live.links[0].tlog.path).read_bytes()
    records, at = [], 0
    while at < len(raw):
        n = 8 + frame_length(raw, at + 8)
        records.append(bytearray(raw[at:at + n]))
        at += n
    with TestClient(app_on(d)) as c:
        bad = b"".join(bytes(r[:-1]) + bytes([r[-1] ^ 0xFF]) for r in records[:3000])
        for name, data in (("bad.tlog", bad), ("empty.tlog", b""), ("text.tlog", b"hi\n" * 99)):
            r = c.post("/api/replay/upload", files={"file": (name, data)}, headers=W)
            assert r.status_code == 422 and "no valid MAVLink frame" in r.text, (name, r.text)
        kept = c.get("/api/replay/sources", headers=R).json()["uploads"]
        assert not {"bad.tlog", "empty.tlog", "text.tlog"} & set(kept)  # none kept
        us = int.from_bytes(records[400][:8], "big") + 365 * 86_400 * 10**6  # a year ahead
        records[400][:8] = us.to_bytes(8, "big")
        leap = b"".join(bytes(r) for r in records)
        assert c.post("/api/replay/upload", files={"file": ("leap.tlog", leap)},
                      headers=W).status_code == 201
        r = c.post("/api/replay", json={"upload": "leap.tlog", "paused": True}, headers=W)
        assert r.status_code == 201 and r.json()["duration_s"] < 60
        r = c.put("/api/replay", json={"seek_s": 1e9}, headers=W)  # it never answered
        assert r.status_code == 200 and r.json()["t_s"] == pytest.approx(
            r.json()["duration_s"], abs=0.5)
        assert r.json()["damage"] == [  # known once read past it
            f"1 time jumps of over 60 s skipped, the first at byte {sum(map(len, records[:400]))}"]
        assert c.get("/api/health").status_code == 200


def test_without_a_record_folder_there_is_nothing_to_upload_to(recorded):
    with TestClient(app_on(None)) as c:
        r = c.post("/api/replay/upload", files={"file": ("a.tlog", b"\0" * 20)}, headers=W)
        assert r.status_code == 404 and "record folder" in r.text
        assert c.get("/api/replay/sources", headers=R).json() == {"sessions": [], "uploads": []}
