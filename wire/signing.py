"""MAVLink 2 signing state of one link and key, shared by every codec of that link.

pymavlink keeps a replay table per ``MAVLink`` object and records a new stream's timestamp
*before* it checks the signature. Both were holes here (issue 14): a codec per peer address
meant a frame replayed from a new address met an empty table and passed; and one forged frame
with a wrong key and a timestamp far ahead locked its stream out, every genuine frame after it
being "older". ``SigningState`` replaces pymavlink's check (``Codec.enable_signing`` installs
``verify``):

1. the signature is checked first (sha256 of key + frame without its last 6 bytes, the
   MAVLink 2 rule); a frame that fails it changes nothing;
2. then its timestamp against the one table of the link, keyed (link id, sysid, compid)
   whatever address or connection the frame came by: not newer than the last verified one
   is a replay; a stream not seen yet is accepted only if at most 60 s behind our clock;
3. only then is the timestamp recorded.

Outgoing timestamps track the clock: each frame is stamped max(last + 1, now) in 10 us units
since 2015-01-01 (the spec's rule, as MAVProxy does), so a long flight's stamps never fall
behind and a station restarted on the link, or a fresh listener, accepts them. The table
persists across restarts (``as_json``/``from_json``), so frames captured before a restart
cannot be replayed after it. Refusals are counted per cause.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from collections.abc import Callable

SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z
NEW_STREAM_SLACK = 60 * 100_000  # a new stream may start at most 60 s behind our clock [10 us]
CAUSES = ("bad_signature", "replayed", "too_old")


def signing_timestamp(unix_s: float) -> int:
    """MAVLink signing timestamp (10 us since 2015-01-01) for a Unix time."""
    return int((unix_s - SIGNING_EPOCH_UNIX_S) * 1e5)


def refused_causes(total: int, *states: SigningState | None) -> str:
    """``38 unsigned, 3 bad signature``: ``total`` refused frames by cause, over the links'
    signing states (what they did not count as forged or replayed was unsigned)."""
    causes = dict.fromkeys(CAUSES, 0)
    for s in states:
        for k, n in (s.refused.items() if s is not None else ()):
            causes[k] += n
    causes = {"unsigned": total - sum(causes.values()), **causes}
    return ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in causes.items() if n)


class SigningState:
    """The key, the replay table and the clock of one signed link."""

    def __init__(self, key: bytes, clock: Callable[[], float],
                 streams: dict[tuple[int, int, int], int] | None = None) -> None:
        if len(key) != 32:
            raise ValueError(f"signing key must be 32 bytes, got {len(key)}")
        self.key, self.clock = key, clock  # clock: Unix seconds (time.time at the edges)
        self.streams: dict[tuple[int, int, int], int] = dict(streams or {})
        self.refused = dict.fromkeys(CAUSES, 0)
        self.newest = 0  # the newest timestamp verified or stamped here

    def now(self) -> int:
        return signing_timestamp(self.clock())

    def verify(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """pymavlink's ``check_signature`` contract: True if the frame may pass."""
        expected = hashlib.sha256(self.key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
            self.refused["bad_signature"] += 1
            return False
        link_id = msgbuf[-13]
        low, high = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        stamp = low + (high << 32)
        stream = (link_id, src_system, src_component)
        last = self.streams.get(stream)
        if last is not None and stamp <= last:
            self.refused["replayed"] += 1
            return False
        if last is None and stamp + NEW_STREAM_SLACK < self.now():
            self.refused["too_old"] += 1
            return False
        self.streams[stream] = stamp
        self.newest = max(self.newest, stamp)
        return True

    def stamp_from(self, current: int) -> int:
        """The timestamp the next outgoing frame carries: max(current, now)."""
        stamp = max(current, self.now())
        self.newest = max(self.newest, stamp)
        return stamp

    # -- persistence -------------------------------------------------------------------------
    def as_json(self) -> dict:
        return {"timestamp": self.newest,
                "streams": {f"{a},{b},{c}": t for (a, b, c), t in self.streams.items()}}

    @staticmethod
    def from_json(data) -> tuple[int, dict[tuple[int, int, int], int]]:
        """(newest timestamp, replay table) from ``as_json`` (or a bare timestamp, the old
        file format); ``ValueError`` if it is neither."""
        if isinstance(data, int):
            return data, {}
        streams = {}
        for key, t in dict(data.get("streams", {})).items():
            a, b, c = (int(p) for p in str(key).split(","))
            streams[(a, b, c)] = int(t)
        return int(data["timestamp"]), streams
