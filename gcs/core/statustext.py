"""STATUSTEXT from the fleet: chunks put back together, and a rate limit per source.

A drone's text says why a command or a parameter was refused, so none of a well-behaved
drone's is lost; but anyone on an unsigned link can send them. Measured before these limits:
1 500 STATUSTEXT from one unregistered sysid became 946 event lines, and a chunked text that
never ends grew the station by 11.4 MB per 100 000 chunks.

- Reassembly (MAVLink 2: ``id`` != 0, the chunk shorter than 50 bytes ends it): at most
  ``MAX_CHUNKS`` chunks per text (a longer one is cut there and said to be cut) and
  ``MAX_PENDING`` unfinished texts per sysid (the oldest is dropped for a new one).
- Rate: ``RATE_HZ`` texts per second per sysid with ``RATE_HZ`` of burst (station monotonic
  clock); beyond it texts are dropped and counted, and ``dropped()`` hands the counts to the
  station's once-a-second housekeeping, which says so in one event per source.
"""

from __future__ import annotations

from wire.linkstats import Budget

MAX_CHUNKS = 20  # 1 000 characters: ArduPilot's longest texts are a few chunks
MAX_PENDING = 4  # unfinished chunked texts kept per sysid
RATE_HZ = 10.0  # texts per second per sysid, and as many of burst


class TextInbox:
    def __init__(self) -> None:
        self._chunks: dict[tuple[int, int], list[str]] = {}  # (sysid, id) -> chunks so far
        self._budget: dict[int, Budget] = {}
        self._dropped: dict[int, int] = {}
        self.dropped_total = 0

    def receive(self, sysid: int, msg, now_s: float) -> str | None:
        """The whole text once its last chunk is in (None before, or when rate-limited)."""
        chunk = msg.text.rstrip("\x00")
        text: str | None = chunk
        if msg.id:
            key = (sysid, msg.id)
            if key not in self._chunks:
                pending = [k for k in self._chunks if k[0] == sysid]
                for old in pending[:max(len(pending) - MAX_PENDING + 1, 0)]:
                    del self._chunks[old]  # dicts keep insertion order: the oldest first
                self._chunks[key] = []
            parts = self._chunks[key]
            parts.append(chunk)
            last = len(msg.text) < 50 or "\x00" in msg.text
            if not last and len(parts) < MAX_CHUNKS:
                return None
            del self._chunks[key]
            text = "".join(parts) + ("" if last else f" [cut at {MAX_CHUNKS} chunks]")
        budget = self._budget.setdefault(sysid, Budget(RATE_HZ))
        if not budget.take(1, now_s):
            self._dropped[sysid] = self._dropped.get(sysid, 0) + 1
            self.dropped_total += 1
            return None
        return text

    @property
    def pending_chunks(self) -> int:
        return sum(len(p) for p in self._chunks.values())

    def dropped(self) -> dict[int, int]:
        """Texts dropped per sysid since the last call."""
        out, self._dropped = self._dropped, {}
        return out
