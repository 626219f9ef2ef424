"""Flight records: one SQLite database (WAL) of sessions, written off the event loop.

Per session: every config revision and who applied it, events (alerts, edits, commands with
their results), the links used with their tlog files, and every drone's formation status
decimated to ``STATUS_HZ`` (x, x_bar, phi, A, e, x_bar_dot_d, ground speed, position, link
loss).

Writes go through a queue to one writer thread that commits every ``COMMIT_EVERY_S``: a
``kill -9`` of the station loses at most that much. Opening the store ends any session left
open (a crash) as *unclean*, at its last stored row, and opens a new one.

Schema migrations are versioned: ``MIGRATIONS[k]`` upgrades version k - 1 to k, applied in
order inside one transaction each; a database newer than this code is refused (never
dropped and recreated).
"""

from __future__ import annotations

import json
import queue
import sqlite3
import threading
import time
from pathlib import Path

SCHEMA_VERSION = 3
STATUS_HZ = 2.0
COMMIT_EVERY_S = 0.5

MIGRATIONS: dict[int, list[str]] = {
    1: [
        "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
        """CREATE TABLE sessions (id INTEGER PRIMARY KEY, started_unix_s REAL NOT NULL,
            ended_unix_s REAL, clean INTEGER, config_name TEXT NOT NULL)""",
        """CREATE TABLE revisions (session_id INTEGER NOT NULL REFERENCES sessions(id),
            revision INTEGER NOT NULL, t_unix_s REAL NOT NULL, who TEXT NOT NULL,
            outcome TEXT NOT NULL, config_json TEXT NOT NULL)""",
        """CREATE TABLE events (session_id INTEGER NOT NULL REFERENCES sessions(id),
            t_unix_s REAL NOT NULL, kind TEXT NOT NULL, sysid INTEGER, text TEXT NOT NULL)""",
        """CREATE TABLE links (session_id INTEGER NOT NULL REFERENCES sessions(id),
            name TEXT NOT NULL, opened_unix_s REAL NOT NULL, tlog_path TEXT)""",
        """CREATE TABLE status (session_id INTEGER NOT NULL REFERENCES sessions(id),
            t_unix_s REAL NOT NULL, sysid INTEGER NOT NULL, time_boot_ms INTEGER NOT NULL,
            x_m REAL, x_bar_m REAL, phi_m REAL, amplitude_m REAL, e_m REAL,
            x_bar_dot_d_mps REAL, groundspeed_mps REAL, lat_deg REAL, lon_deg REAL)""",
        "CREATE INDEX status_by_session ON status (session_id, sysid, t_unix_s)",
    ],
    2: [  # altitude and the drone's revision joined the decimated status
        "ALTER TABLE status ADD COLUMN alt_m REAL",
        "ALTER TABLE status ADD COLUMN revision INTEGER",
    ],
    3: [  # link loss per drone (sequence gaps on its primary link, since the link opened)
        "ALTER TABLE status ADD COLUMN loss_pct REAL",
    ],
}

STATUS_COLUMNS = ("session_id", "t_unix_s", "sysid", "time_boot_ms", "x_m", "x_bar_m", "phi_m",
                  "amplitude_m", "e_m", "x_bar_dot_d_mps", "groundspeed_mps", "lat_deg",
                  "lon_deg", "alt_m", "revision", "loss_pct")


def schema_version(db: sqlite3.Connection) -> int:
    has_meta = db.execute("SELECT 1 FROM sqlite_master WHERE name = 'meta'").fetchone()
    if not has_meta:
        return 0
    row = db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
    return int(row[0]) if row else 0


class StoreError(RuntimeError):
    """A session store this station cannot use: the message names the file and why; nothing
    in it was changed."""


def _too_new(found: int, path) -> StoreError:
    return StoreError(f"{path}: session store schema {found}, newer than this station's "
                      f"({SCHEMA_VERSION}): upgrade formation-gcs; nothing was changed")


def unusable(path, exc: Exception) -> StoreError:
    """The store at ``path`` could not be read as one (SQLite said ``exc``)."""
    return StoreError(f"{path}: not a usable session store ({exc}); nothing was changed: move "
                      "it aside or give another record folder")


def check_store(path: str | Path) -> None:
    """Read-only look at an existing store: ``StoreError`` if it is not one (random bytes, a
    truncated or damaged file) or is newer than this station, before anything writes to it."""
    path = Path(path)
    if not path.exists():
        return
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            db.execute("PRAGMA quick_check").fetchall()
            found = schema_version(db)
        finally:
            db.close()
    except sqlite3.DatabaseError as exc:
        raise unusable(path, exc) from None
    if found > SCHEMA_VERSION:
        raise _too_new(found, path)


def probe_store(path: str | Path) -> None:
    """``check_store``, and ``StoreError`` if another station holds it (the lock is taken and
    let go at once)."""
    check_store(path)
    if Path(path).parent.is_dir():
        _lock(Path(path)).close()


def migrate(db: sqlite3.Connection, path="the records database") -> int:
    """Upgrade ``db`` to ``SCHEMA_VERSION``; returns the version it had."""
    found = schema_version(db)
    if found > SCHEMA_VERSION:
        raise _too_new(found, path)
    for k in range(found + 1, SCHEMA_VERSION + 1):
        with db:
            for stmt in MIGRATIONS[k]:
                db.execute(stmt)
            db.execute("INSERT OR REPLACE INTO meta VALUES ('schema_version', ?)", (str(k),))
    return found


class NoSessionError(KeyError):
    """No session ``session_id`` in the store: ``str()`` names the store's file (for the
    CLI), ``public`` does not (for the web, whose errors must not reveal server paths)."""

    def __init__(self, session_id: int, path, known: list[int]) -> None:
        self.public = f"no session {session_id} (sessions: {known})"
        super().__init__(f"no session {session_id} in {path} (sessions: {known})")

    def __str__(self) -> str:
        return str(self.args[0])


def require_session(db: sqlite3.Connection, path, session_id: int) -> None:
    """Raise ``NoSessionError`` unless the store holds ``session_id`` (an id out of SQLite's
    64-bit range is simply not there)."""
    found = (-(1 << 63) <= session_id < 1 << 63 and db.execute(
        "SELECT 1 FROM sessions WHERE id = ?", (session_id,)).fetchone() is not None)
    if not found:
        known = [r[0] for r in db.execute("SELECT id FROM sessions ORDER BY id")]
        raise NoSessionError(session_id, path, known)


class Recorder:
    """The session store. ``record_*`` calls only enqueue (safe on the event loop)."""

    def __init__(self, path: str | Path, config_name: str) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = _lock(self.path)  # one station per store: the second is refused
        try:
            check_store(self.path)
            db = sqlite3.connect(self.path)
            try:
                db.execute("PRAGMA journal_mode=WAL")
                self.migrated_from = migrate(db, self.path)
                self.unclean = self._end_unclean(db)
                with db:
                    cur = db.execute("INSERT INTO sessions (started_unix_s, config_name) "
                                     "VALUES (?, ?)", (time.time(), config_name))
            finally:
                db.close()
        except sqlite3.DatabaseError as exc:
            self._lock.close()
            raise unusable(self.path, exc) from None
        except BaseException:
            self._lock.close()
            raise
        self.session_id = int(cur.lastrowid)
        self._q: queue.Queue = queue.Queue()
        self._last_status: dict[int, float] = {}
        self.rows_written = 0
        self._thread = threading.Thread(target=self._writer, name="fgcs-recorder", daemon=True)
        self._thread.start()

    @staticmethod
    def _end_unclean(db: sqlite3.Connection) -> list[int]:
        """Sessions left open by a crash: ended at their last row, marked unclean."""
        open_ids = [r[0] for r in db.execute("SELECT id FROM sessions WHERE ended_unix_s IS NULL")]
        with db:
            for sid in open_ids:
                last = max((db.execute(f"SELECT MAX(t_unix_s) FROM {t} WHERE session_id = ?",
                                       (sid,)).fetchone()[0] or 0.0)
                           for t in ("status", "events", "revisions"))
                start = db.execute("SELECT started_unix_s FROM sessions WHERE id = ?",
                                   (sid,)).fetchone()[0]
                db.execute("UPDATE sessions SET ended_unix_s = ?, clean = 0 WHERE id = ?",
                           (max(last, start), sid))
        return open_ids

    # -- what the station records -----------------------------------------------------------
    def status_due(self, sysid: int, now_unix_s: float) -> bool:
        """Whether a status of ``sysid`` would be kept now (at most ``STATUS_HZ``)."""
        return now_unix_s - self._last_status.get(sysid, -1e9) >= 1.0 / STATUS_HZ

    def record_status(self, v, now_unix_s: float, loss_pct: float | None = None) -> None:
        """A drone's status, at most ``STATUS_HZ`` per drone; ``loss_pct`` [%] its link's."""
        s = v.status
        if s is None or not self.status_due(v.sysid, now_unix_s):
            return
        self._last_status[v.sysid] = now_unix_s
        tel = v.telemetry
        self._q.put(("status", (self.session_id, now_unix_s, v.sysid, s.time_boot_ms, s.x_m,
                                s.x_bar_m, s.phi_m, s.amplitude_m, s.e_m, s.x_bar_dot_d_mps,
                                tel.get("groundspeed_mps"), tel.get("lat_deg"),
                                tel.get("lon_deg"), tel.get("alt_m"), s.revision, loss_pct)))

    def record_event(self, kind: str, sysid: int | None, text: str) -> None:
        self._q.put(("events", (self.session_id, time.time(), kind, sysid, text)))

    def record_revision(self, revision: int, who: str, outcome: str, config) -> None:
        self._q.put(("revisions", (self.session_id, revision, time.time(), who, outcome,
                                   json.dumps(config.model_dump(mode="json")))))

    def record_link(self, name: str, tlog_path: str | None) -> None:
        self._q.put(("links", (self.session_id, name, time.time(), tlog_path)))

    # -- the writer thread -------------------------------------------------------------------
    def _writer(self) -> None:
        db = sqlite3.connect(self.path)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=NORMAL")
        sql = {"status": f"INSERT INTO status ({', '.join(STATUS_COLUMNS)}) VALUES "
                         f"({', '.join('?' * len(STATUS_COLUMNS))})",
               "events": "INSERT INTO events VALUES (?, ?, ?, ?, ?)",
               "revisions": "INSERT INTO revisions VALUES (?, ?, ?, ?, ?, ?)",
               "links": "INSERT INTO links VALUES (?, ?, ?, ?)"}
        done = False
        while not done:
            batch = []
            deadline = time.monotonic() + COMMIT_EVERY_S
            while time.monotonic() < deadline:
                try:
                    item = self._q.get(timeout=max(deadline - time.monotonic(), 0.001))
                except queue.Empty:
                    break
                if item is None:
                    done = True
                    break
                batch.append(item)
            if batch:
                with db:
                    for table, row in batch:
                        db.execute(sql[table], row)
                self.rows_written += len(batch)
        with db:
            db.execute("UPDATE sessions SET ended_unix_s = ?, clean = 1 WHERE id = ?",
                       (time.time(), self.session_id))
        db.close()

    def close(self) -> None:
        """Flush what is queued, end the session cleanly, let the store go."""
        self._q.put(None)
        self._thread.join(timeout=10)
        self._lock.close()


def _lock(path: Path):
    """An exclusive lock on ``<store>.lock``, held while the station records: a second station
    on the same folder would otherwise mark the running one's session as ended and unclean."""
    import fcntl
    import os

    f = open(path.with_name(path.name + ".lock"), "a+")  # held until the recorder closes
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        holder = f.read().strip() or "?"
        f.close()
        raise StoreError(f"{path}: in use by another station (pid {holder}); give this one "
                         "another record folder (--record-dir / --db)") from None
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    return f


# -- reading back ------------------------------------------------------------------------------
def sessions(path: str | Path) -> list[dict]:
    db = sqlite3.connect(path)
    try:
        rows = db.execute("SELECT s.id, s.started_unix_s, s.ended_unix_s, s.clean, "
                          "s.config_name, COUNT(t.sysid) FROM sessions s LEFT JOIN status t "
                          "ON t.session_id = s.id GROUP BY s.id ORDER BY s.id").fetchall()
    finally:
        db.close()
    return [{"id": r[0], "started_unix_s": r[1], "ended_unix_s": r[2],
             "clean": None if r[3] is None else bool(r[3]), "config": r[4], "status_rows": r[5]}
            for r in rows]


def session_sources(path: str | Path, session_id: int) -> tuple[list[Path], dict | None]:
    """A session's tlogs (those still on disk) and its last running config (as stored)."""
    db = sqlite3.connect(path)
    try:
        require_session(db, path, session_id)
        tlogs = [Path(r[0]) for r in db.execute(
            "SELECT tlog_path FROM links WHERE session_id = ? AND tlog_path IS NOT NULL "
            "ORDER BY opened_unix_s", (session_id,))]
        row = db.execute("SELECT config_json FROM revisions WHERE session_id = ? AND outcome "
                         "IN ('running', 'applied') ORDER BY t_unix_s DESC",
                         (session_id,)).fetchone()
    finally:
        db.close()
    return [t for t in tlogs if t.is_file()], json.loads(row[0]) if row else None


def export_status(path: str | Path, session_id: int, out: str | Path, fmt: str = "csv") -> int:
    """Write a session's decimated status to ``out`` (csv or parquet); returns the rows."""
    db = sqlite3.connect(path)
    try:
        require_session(db, path, session_id)
        cols = STATUS_COLUMNS[1:]
        rows = db.execute(f"SELECT {', '.join(cols)} FROM status WHERE session_id = ? "
                          "ORDER BY t_unix_s, sysid", (session_id,)).fetchall()
    finally:
        db.close()
    if fmt == "csv":
        import csv

        with Path(out).open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            w.writerows(rows)
    elif fmt == "parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise RuntimeError("parquet export needs pyarrow: pip install "
                               "'formation-gcs[parquet]'") from None
        table = pa.table({c: [r[k] for r in rows] for k, c in enumerate(cols)})
        pq.write_table(table, out)
    else:
        raise ValueError(f"format {fmt!r}: expected csv or parquet")
    return len(rows)
