"""Per-link statistics and the relay's byte budget.

``LinkStats``: frames and bytes in/out, damaged frames, unknown ids, refused signatures, and
loss from sequence gaps per (sysid, compid) stream (``SeqTracker``): a jump of d in the 8-bit
sequence is d - 1 lost frames; a repeat is a duplicate; a step back of more than half the
range is taken as reordering (not counted as loss). ``Budget``: a token bucket of bytes per
second with one second of burst.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from wire.codec import CodecStats


@dataclass
class SeqTracker:
    """Sequence-gap loss of one (sysid, compid) stream on one link."""

    received: int = 0
    lost: int = 0
    duplicates: int = 0
    last: int | None = None

    def add(self, seq: int) -> None:
        if self.last is not None:
            d = (seq - self.last) % 256
            if d == 0:
                self.duplicates += 1
                return
            if d > 128:  # older than the last one: reordered, not lost
                self.received += 1
                return
            self.lost += d - 1
        self.received += 1
        self.last = seq

    @property
    def loss_pct(self) -> float:
        total = self.received + self.lost
        return 100.0 * self.lost / total if total else 0.0


@dataclass
class LinkStats(CodecStats):
    """A link's counters: its codecs' (summed over peers) and the link's own below."""

    refused_peers: int = 0  # new sources past a listener's peer cap
    over_budget: int = 0  # relay messages skipped to stay within the link's budget
    send_errors: int = 0  # link down, buffer full, OS error
    rate_in_hz: float = 0.0
    rate_out_hz: float = 0.0
    streams: dict[tuple[int, int], SeqTracker] = field(default_factory=dict)
    _by_sysid: dict[int, list[SeqTracker]] = field(default_factory=dict, repr=False)
    _last: tuple[float, int, int] | None = None

    def tracker(self, sysid: int, compid: int) -> SeqTracker:
        tr = self.streams.get((sysid, compid))
        if tr is None:
            tr = self.streams[(sysid, compid)] = SeqTracker()
            self._by_sysid.setdefault(sysid, []).append(tr)
        return tr

    def loss_pct(self, sysid: int | None = None) -> float:
        ts = list(self.streams.values()) if sysid is None else self._by_sysid.get(sysid, [])
        lost, got = sum(t.lost for t in ts), sum(t.received for t in ts)
        return 100.0 * lost / (lost + got) if lost + got else 0.0

    def tick(self, now_s: float) -> None:
        """Update the message rates (call about once a second)."""
        if self._last is not None and now_s > self._last[0]:
            dt = now_s - self._last[0]
            self.rate_in_hz = (self.frames_in - self._last[1]) / dt
            self.rate_out_hz = (self.frames_out - self._last[2]) / dt
        self._last = (now_s, self.frames_in, self.frames_out)


class Budget:
    """Token bucket of bytes per second, with one second of burst."""

    def __init__(self, rate_Bps: float | None) -> None:
        self.rate = rate_Bps
        self.tokens = rate_Bps or 0.0
        self._t: float | None = None

    def take(self, nbytes: int, now_s: float) -> bool:
        if self.rate is None:
            return True
        if self._t is not None:
            self.tokens = min(self.rate, self.tokens + (now_s - self._t) * self.rate)
        self._t = now_s
        if self.tokens < nbytes:
            return False
        self.tokens -= nbytes
        return True


__all__ = ["Budget", "LinkStats", "SeqTracker"]
