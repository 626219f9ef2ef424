"""Replay a tlog through the same pipeline as a live link, sending nothing anywhere.

``read_tlog`` walks the standard tlog format (big-endian uint64 Unix µs, then one MAVLink 1
or 2 frame; ours, QGroundControl's, MAVProxy's, mavlogdump's) and stops at the first damage,
saying at which byte and why (a truncated last frame after a crash, a bad magic byte, a
timestamp running backwards by more than a day). A timestamp more than ``MAX_JUMP_US`` ahead of
the record before is a jump, counted and skipped: that record is replayed at the time before
it, and if the records after it carry on from its time (a real gap, or a first record stamped
0) the replay's time carries on from before the jump, so replay time never leaps a year and a
seek or a relay tick never walks through it. Frames the decoder refuses (a bad checksum)
are counted with the first one's offset; a tlog without one valid frame is an error.

``Replay`` feeds the frames to a ``Station`` through a ``ReplayLink`` whose transport does not
exist, on a virtual clock taken from the tlog's timestamps, so the registry, the ground
monitor, the gap history and the web app's views work on it exactly as live. The relay,
heartbeats and TIMESYNC are off: a replay never sends anything to a real link. Frames the
station itself sent (its own sysid) are skipped by the station as they are live.
"""

from __future__ import annotations

import heapq
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from wire.links import Link
from wire.urls import LinkUrl

_STAMP = struct.Struct(">Q")
MAX_BACKWARDS_US = 86_400 * 10**6
MAX_JUMP_US = 60 * 10**6  # a record further ahead than this of the one before: a time jump


@dataclass
class TlogEnd:
    frames: int = 0
    stopped_at: int | None = None  # byte offset of the damage, None if read to the end
    reason: str = ""
    offset: int = 0  # byte offset of the record just read
    jumps: int = 0  # timestamps that leapt ahead (skipped)
    first_jump_at: int | None = None
    bad_frames: int = 0  # frames the decoder refused (counted by ``Replay``)
    first_bad_at: int | None = None

    def damage(self) -> list[str]:
        """What was wrong with the file, one line each (empty: nothing)."""
        out = []
        if self.bad_frames:
            out.append(f"{self.bad_frames} damaged frames (bad checksum), the first at byte "
                       f"{self.first_bad_at}")
        if self.jumps:
            out.append(f"{self.jumps} time jumps of over {MAX_JUMP_US / 1e6:g} s skipped, the "
                       f"first at byte {self.first_jump_at}")
        if self.stopped_at is not None:
            out.append(f"stopped at byte {self.stopped_at}: {self.reason}")
        return out


def frame_length(buf: bytes, at: int) -> int | None:
    """Length of the MAVLink frame starting at ``at`` (None if there is no frame magic)."""
    magic = buf[at]
    if magic == 0xFD:  # v2: 10-byte header + payload + 2 CRC (+ 13 signature)
        if at + 3 > len(buf):
            return 12
        return 12 + buf[at + 1] + (13 if buf[at + 2] & 0x01 else 0)
    if magic == 0xFE:  # v1: 6-byte header + payload + 2 CRC
        if at + 2 > len(buf):
            return 8
        return 8 + buf[at + 1]
    return None


def read_tlog(path: str | Path, end: TlogEnd | None = None) -> Iterator[tuple[int, bytes]]:
    """(unix µs, frame) pairs; ``end`` reports how many and where reading stopped."""
    end = end if end is not None else TlogEnd()
    buf = Path(path).read_bytes()
    at, last_us = 0, None  # last_us: the previous record's time as yielded
    skew, jumped = 0, None  # skew: µs taken out by jumps; jumped: raw µs of a jump just seen
    while at < len(buf):
        if at + 8 > len(buf):
            end.stopped_at, end.reason = at, "truncated timestamp"
            return
        (us,) = _STAMP.unpack_from(buf, at)
        if at + 9 > len(buf):
            end.stopped_at, end.reason = at, "truncated frame"
            return
        n = frame_length(buf, at + 8)
        if n is None:
            end.stopped_at = at
            end.reason = f"no MAVLink frame at byte {at + 8} (0x{buf[at + 8]:02x})"
            return
        if at + 8 + n > len(buf):
            end.stopped_at, end.reason = at, f"truncated frame ({len(buf) - at - 8} of {n} bytes)"
            return
        if jumped is not None and abs(us - jumped) <= MAX_JUMP_US:
            skew = jumped - last_us  # time carries on from the far side: a real gap
        jumped = None
        t = us - skew
        if last_us is not None and t + MAX_BACKWARDS_US < last_us:
            end.stopped_at, end.reason = at, "timestamp runs backwards: not a tlog record"
            return
        if last_us is not None and t - last_us > MAX_JUMP_US:
            end.jumps += 1
            end.first_jump_at = at if end.first_jump_at is None else end.first_jump_at
            jumped, t = us, last_us
        end.offset = at
        yield t, buf[at + 8:at + 8 + n]
        end.frames += 1
        last_us = t
        at += 8 + n


class ReplayLink(Link):
    """A link with no transport: what the station would send goes nowhere (counted)."""

    async def open(self) -> None:
        self.up = True

    def _transmit(self, data: bytes, addr) -> bool:
        return False

    def describe(self) -> str:
        return f"replay:{self.url.host}"


def replay_station(cfg):
    """A station for a replay: the config's relay rate, sysid and lost timeout, no link of its
    own (``Replay`` brings its replay links), no recorder."""
    from gcs.core.station import Station

    st = cfg.station
    return Station(cfg, [], relay_hz=st.relay_hz, sysid=st.sysid, lost_after_s=st.lost_after_s)


class Replay:
    """Drive a station from one tlog or several (one per link, merged on their timestamps):
    ``step()`` one frame at a time, ``advance(t_s)`` up to a replay time, or ``run(speed)``.

    Each tlog gets its own ``ReplayLink``, so a drone heard on two links is seen as redundant
    exactly as it was live. Replay time ``now_s`` [s] counts from the first frame of all;
    ``t0_unix_s`` is that frame's Unix time.
    """

    def __init__(self, station, path: str | Path | list[str | Path]) -> None:
        paths = [Path(p) for p in (path if isinstance(path, list | tuple) else [path])]
        if not paths:
            raise ValueError("nothing to replay: no tlog given")
        self.station, self.paths = station, paths
        self.ends = [TlogEnd() for _ in paths]
        self.links = [ReplayLink(LinkUrl("udpin", p.name, 0), station._on_frame, station.sysid,
                                 190) for p in paths]
        station.links = list(self.links)
        for link in self.links:
            link.up = True
        self._frames = heapq.merge(*(((us, k, f, e.offset) for us, f in read_tlog(p, e))
                                     for k, (p, e) in enumerate(zip(paths, self.ends,
                                                                    strict=True))))
        self._next: tuple[int, int, bytes, int] | None = None
        self.t0_us: int | None = None
        self.now_s = 0.0
        self.frames = 0
        self._next_relay_s = 0.0
        self._next_second_s = 0.0
        self.paused = False

    @property
    def link(self) -> ReplayLink:
        return self.links[0]

    @property
    def end(self) -> TlogEnd:
        """Where reading stopped: the first damaged tlog's end, else the first tlog's."""
        return next((e for e in self.ends if e.stopped_at is not None), self.ends[0])

    @property
    def t0_unix_s(self) -> float | None:
        return None if self.t0_us is None else self.t0_us / 1e6

    def damage(self) -> list[str]:
        """Every tlog's damage, one line each, prefixed by its name when there are several."""
        many = len(self.paths) > 1
        return [f"{p.name}: {d}" if many else d
                for p, e in zip(self.paths, self.ends, strict=True) for d in e.damage()]

    @property
    def valid_frames(self) -> int:
        return sum(link.stats.frames_in for link in self.links)

    def require_frames(self) -> None:
        """``ValueError`` naming the damage if nothing read so far was a valid frame."""
        if self.valid_frames == 0:
            raise ValueError("no valid MAVLink frame: not a tlog, or damaged throughout"
                             + "".join(f"; {d}" for d in self.damage()))

    def _peek(self) -> tuple[int, int, bytes, int] | None:
        if self._next is None:
            self._next = next(self._frames, None)
        return self._next

    def next_s(self) -> float | None:
        """Replay time of the next frame (None at the end)."""
        nxt = self._peek()
        if nxt is None:
            return None
        return 0.0 if self.t0_us is None else (nxt[0] - self.t0_us) / 1e6

    def step(self) -> bool:
        """Feed one frame; False at the end (or at the damage)."""
        nxt = self._peek()
        if nxt is None:
            return False
        self._next = None
        us, k, frame, offset = nxt
        if self.t0_us is None:
            self.t0_us = us
        self.now_s = max(self.now_s, (us - self.t0_us) / 1e6)  # merged tlogs: never back
        src = frame[5] if frame[0] == 0xFD else frame[3]
        link, end = self.links[k], self.ends[k]
        bad = link.stats.bad_frames
        link.received(frame, ("replay", src), self.now_s)
        if link.stats.bad_frames > bad:
            end.bad_frames += 1
            end.first_bad_at = offset if end.first_bad_at is None else end.first_bad_at
        self.frames += 1
        self._tick()
        return True

    def advance(self, t_s: float, max_frames: int | None = None) -> bool:
        """Feed every frame up to replay time ``t_s`` (at most ``max_frames``); False once the
        tlogs are exhausted."""
        n = 0
        while max_frames is None or n < max_frames:
            nxt = self.next_s()
            if nxt is None:
                self.station.monitor.flush()
                return False
            if nxt > t_s:
                self.now_s = max(self.now_s, t_s)
                self._tick()
                break
            self.step()
            n += 1
        return True

    def _tick(self) -> None:
        st, now = self.station, self.now_s
        if now - self._next_relay_s > MAX_JUMP_US / 1e6:  # a seek far ahead: no round between
            self._next_relay_s = now
        while now >= self._next_relay_s:  # what run() does live, minus anything it sends
            st.fleet.check_lost(self._next_relay_s)
            st.watch_alerts(self._next_relay_s)
            st.history.update(st, self._next_relay_s)
            st.monitor.flush()
            st._record_gap(self._next_relay_s)
            self._next_relay_s += 1.0 / st.relay_hz
        if now >= self._next_second_s:
            st.fleet.evaluate(now)
            st.monitor.update(now, {i for i, v in st.vehicles.items() if not v.lost})
            self._next_second_s = now + 1.0

    def run(self, speed: float | None = None, out=None) -> TlogEnd:
        """Replay to the end; ``speed`` x real time (None: as fast as possible)."""
        start, next_line = time.monotonic(), 1.0
        while True:
            while self.paused:
                time.sleep(0.05)
            if not self.step():
                break
            if speed:
                wait = start + self.now_s / speed - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            if out is not None and self.now_s >= next_line:
                out(self.station.status_line(self.now_s))
                next_line += 1.0
        self.station.monitor.flush()  # every fix read is processed
        return self.end


def check_tlog(path: str | Path, cfg) -> None:
    """``ValueError`` naming what is wrong unless the tlog holds a valid MAVLink frame (it is
    empty, random, text, or damaged throughout); read only up to its first valid frame."""
    replay = Replay(replay_station(cfg), path)
    while replay.valid_frames == 0 and replay.step():
        pass
    replay.require_frames()


def tlog_span_s(paths: list[str | Path]) -> tuple[float, float]:
    """(first, last) Unix time [s] over the tlogs' readable records."""
    lo, hi = float("inf"), float("-inf")
    for p in paths:
        for us, _ in read_tlog(p):
            lo = min(lo, us / 1e6)
            hi = max(hi, us / 1e6)
    if lo == float("inf"):
        raise ValueError(f"no readable MAVLink record in {', '.join(map(str, paths))}")
    return lo, hi
