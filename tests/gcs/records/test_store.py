"""The session store: migrations, crash recovery, and a real `kill -9` of a station."""

import signal
import socket
import sqlite3
import subprocess
import time
from types import SimpleNamespace

import pytest

from gcs.records.store import (
    MIGRATIONS,
    SCHEMA_VERSION,
    Recorder,
    StoreError,
    migrate,
    schema_version,
)
from tests import FGCS, ROOT
from wire.messages import FormationStatus


def vehicle(sysid, ms):
    return SimpleNamespace(sysid=sysid, telemetry={"groundspeed_mps": 8.0, "lat_deg": 37.0,
                                                   "lon_deg": -3.5, "alt_m": 720.0},
                           status=FormationStatus(ms, 3, 10.0, 9.0, 8.0, 0.1, 0.2, 1.5, 0.3, 7.9))


def test_a_version_1_database_is_migrated_in_place_keeping_its_rows(tmp_path):
    path = tmp_path / "old.sqlite"
    db = sqlite3.connect(path)
    for stmt in MIGRATIONS[1]:
        db.execute(stmt)
    db.execute("INSERT INTO meta VALUES ('schema_version', '1')")
    db.execute("INSERT INTO sessions VALUES (1, 100.0, 200.0, 1, 'old')")
    db.execute("INSERT INTO status VALUES (1, 150.0, 2, 5000, 1, 2, 3, 4, 5, 6, 7, 8, 9)")
    db.commit()
    db.close()
    rec = Recorder(path, "new")
    rec.close()
    db = sqlite3.connect(path)
    assert rec.migrated_from == 1 and schema_version(db) == SCHEMA_VERSION
    assert db.execute("SELECT sysid, x_m, alt_m FROM status WHERE session_id = 1").fetchall() \
        == [(2, 1.0, None)]
    assert [r[0] for r in db.execute("SELECT config_name FROM sessions ORDER BY id")] == \
        ["old", "new"]


def test_a_version_2_database_gains_link_loss_and_keeps_its_rows(tmp_path):
    path = tmp_path / "v2.sqlite"
    db = sqlite3.connect(path)
    for k in (1, 2):
        for stmt in MIGRATIONS[k]:
            db.execute(stmt)
    db.execute("INSERT INTO meta VALUES ('schema_version', '2')")
    db.execute("INSERT INTO sessions VALUES (1, 100.0, 200.0, 1, 'v2')")
    db.execute("INSERT INTO status VALUES (1, 150.0, 4, 5000, 1, 2, 3, 4, 5, 6, 7, 8, 9, 700, 2)")
    db.commit()
    db.close()
    rec = Recorder(path, "v3")
    rec.record_status(vehicle(4, 1000), time.time(), loss_pct=12.5)
    rec.close()
    db = sqlite3.connect(path)
    assert rec.migrated_from == 2 and schema_version(db) == SCHEMA_VERSION == 3
    assert db.execute("SELECT session_id, alt_m, revision, loss_pct FROM status ORDER BY "
                      "session_id").fetchall() == [(1, 700.0, 2, None), (2, 720.0, 3, 12.5)]


def test_a_newer_database_is_refused_untouched(tmp_path):
    path = tmp_path / "future.sqlite"
    db = sqlite3.connect(path)
    migrate(db)
    db.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    db.commit()
    db.close()
    before = path.read_bytes()
    with pytest.raises(StoreError, match="schema 99, newer than this station"):
        Recorder(path, "delta_3")
    # "nothing was changed" is true: not even WAL mode (it was switched on before the check)
    assert path.read_bytes() == before and not path.with_name("future.sqlite-wal").exists()


def _fgcs(*args, timeout=60):
    return subprocess.run([FGCS, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def test_a_damaged_store_is_named_not_a_traceback(tmp_path):
    good = tmp_path / "good.sqlite"
    Recorder(good, "delta_3").close()
    stores = {"random.sqlite": bytes(range(256)) * 64,
              "truncated.sqlite": good.read_bytes()[:3000]}
    for name, data in stores.items():
        folder = tmp_path / name.split(".")[0]
        folder.mkdir()
        (folder / "sessions.sqlite").write_bytes(data)
        for cmd in (("sessions", "--db", str(folder / "sessions.sqlite")),
                    ("station", "--config", "configs/delta_3.yaml", "--link",
                     "udpin:127.0.0.1:0", "--record-dir", str(folder), "--duration", "1")):
            r = _fgcs(*cmd)
            assert r.returncode == 2, (name, cmd[0], r.returncode, r.stderr[-500:])
            assert "Traceback" not in r.stderr and "not a usable session store" in r.stderr
        assert (folder / "sessions.sqlite").read_bytes() == data  # left as it was


def test_a_second_station_on_the_same_store_is_refused_and_the_first_keeps_recording(
        tmp_path):
    path = tmp_path / "sessions.sqlite"
    first = Recorder(path, "delta_3")
    try:
        with pytest.raises(StoreError, match="in use by another station"):
            Recorder(path, "delta_3")
        r = _fgcs("station", "--config", "configs/delta_3.yaml", "--link", "udpin:127.0.0.1:0",
                  "--record-dir", str(tmp_path), "--duration", "1")
        assert r.returncode == 2 and "in use by another station" in r.stderr, r.stderr[-500:]
        db = sqlite3.connect(path)  # the running station's session: still open, not unclean
        assert db.execute("SELECT ended_unix_s, clean FROM sessions WHERE id = ?",
                          (first.session_id,)).fetchone() == (None, None)
        db.close()
    finally:
        first.close()
    Recorder(path, "delta_3").close()  # once it has stopped, the store is free again


def test_status_is_decimated_and_a_crash_leaves_an_unclean_session(tmp_path):
    path = tmp_path / "s.sqlite"
    rec = Recorder(path, "delta_3")
    t0 = time.time()
    for k in range(50):  # 10 Hz for 5 s of statuses: 2 Hz kept
        rec.record_status(vehicle(1, k * 100), t0 + k * 0.1)
    rec.record_event("lost", 1, "drone 1 lost")
    time.sleep(0.8)  # one commit period, then "crash": the writer never closes, and the
    rec._lock.close()  # kernel lets go of a dead process's flock (the kill -9 test: for real)
    again = Recorder(path, "delta_3")
    again.close()
    db = sqlite3.connect(path)
    assert again.unclean == [rec.session_id]
    rows = db.execute("SELECT t_unix_s FROM status WHERE session_id = ?",
                      (rec.session_id,)).fetchall()
    assert len(rows) == 10
    clean, ended = db.execute("SELECT clean, ended_unix_s FROM sessions WHERE id = ?",
                              (rec.session_id,)).fetchone()
    assert clean == 0 and ended == pytest.approx(max(r[0] for r in rows), abs=1.0)
    assert db.execute("SELECT clean FROM sessions WHERE id = ?",
                      (again.session_id,)).fetchone()[0] == 1


def test_a_station_killed_with_sigkill_loses_at_most_the_last_second(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    args = [FGCS, "station", "--config", "configs/delta_3.yaml", "--link",
            f"udpin:127.0.0.1:{port}", "--record-dir", str(tmp_path)]
    station = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    swarm = subprocess.Popen([FGCS, "sim", "swarm", "configs/delta_3.yaml", "--gcs",
                              f"udp:127.0.0.1:{port}", "--speedup", "2", "--duration", "40"],
                             cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(8.0)
        killed_at = time.time()
        station.send_signal(signal.SIGKILL)
        station.wait(timeout=10)
        db = sqlite3.connect(tmp_path / "sessions.sqlite")
        (sid,) = db.execute("SELECT id FROM sessions").fetchone()
        last = {r[0]: r[1] for r in db.execute(
            "SELECT sysid, MAX(t_unix_s) FROM status WHERE session_id = ? GROUP BY sysid",
            (sid,))}
        assert sorted(last) == [1, 2, 3]
        assert all(killed_at - t < 1.0 + 1.0 / 2.0 for t in last.values()), (killed_at, last)
        assert db.execute("SELECT ended_unix_s FROM sessions").fetchone()[0] is None
        db.close()
        again = subprocess.run([*args, "--duration", "2"], cwd=ROOT, capture_output=True,
                               text=True, timeout=60)
        assert again.returncode == 0, again.stderr
        assert f"ended 1 unclean session(s) [{sid}]" in again.stdout
    finally:
        swarm.kill()
        swarm.wait()
        if station.poll() is None:
            station.kill()
    db = sqlite3.connect(tmp_path / "sessions.sqlite")
    assert db.execute("SELECT clean FROM sessions ORDER BY id").fetchall() == [(0,), (1,)]


def test_a_session_exports_to_csv_and_parquet(tmp_path):
    import csv

    import pyarrow.parquet as pq

    path = tmp_path / "s.sqlite"
    rec = Recorder(path, "delta_3")
    t0 = time.time()
    for k in range(20):
        for sysid in (1, 2):
            rec.record_status(vehicle(sysid, k * 500), t0 + k * 0.5)
    rec.close()
    csv_out, pq_out = tmp_path / "s.csv", tmp_path / "s.parquet"
    r = subprocess.run([FGCS, "export", str(rec.session_id), "--db", str(path), "--out",
                        str(csv_out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "wrote 40 rows" in r.stdout, r.stderr
    rows = list(csv.DictReader(csv_out.open()))
    assert len(rows) == 40 and rows[0]["x_bar_m"] == "9.0" and rows[0]["alt_m"] == "720.0"
    r = subprocess.run([FGCS, "export", str(rec.session_id), "--db", str(path), "--format",
                        "parquet", "--out", str(pq_out)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    table = pq.read_table(pq_out)
    assert table.num_rows == 40 and table.column("sysid").to_pylist()[:2] == [1, 2]
    r = subprocess.run([FGCS, "export", "7", "--db", str(path)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "no session 7" in r.stderr
    r = subprocess.run([FGCS, "sessions", "--db", str(path)], capture_output=True, text=True,
                       timeout=60)
    assert "delta_3" in r.stdout and "40 rows" in r.stdout and "clean" in r.stdout
