"""A peer's clock seen from here: its time now, from the stamps of what it sent.

Two clocks meet on every link: the peer's own (a drone's time_boot_ms, which runs at the
simulation's speedup under SITL or a simulated swarm) and this side's monotonic clock
(``local_s``). Ages that cross the link must be taken in the peer's clock; converting a
wall-clock latency at a fixed rate of 1 is what made a flight's result depend on the speedup.

Every frame stamped ``remote_s`` that arrives at ``local_s`` bounds the peer's clock from below
(it was at least ``remote_s`` then: transit and queueing are never negative). The estimate is
the tightest bound over the last ``samples`` arrivals, each advanced at the measured rate, so a
burst of frames queued in a socket under load does not make them look young. A TIMESYNC round
trip (``exchange``) adds the peer's clock at the round trip's midpoint, which removes the
bound's one remaining bias (the least one-way latency) where the link is symmetric. A stamp
more than ``REBOOT_BACK_S`` behind the estimate means the peer rebooted: it starts again.
"""

from __future__ import annotations

from collections import deque

SAMPLES = 30  # recent bounds kept (3 s of 10 Hz status, 1.5 s of 20 Hz position)
RATE_AFTER_S = 0.5  # local seconds of stamps before the rate is measured
REBOOT_BACK_S = 2.0  # farther back than any queueing: the peer's clock restarted
AGREE_S = 1.0  # a round trip's clock reading farther than this from the stamps' is not ours


class PeerClock:
    """Estimate of a peer's clock [s] at a local monotonic time [s]."""

    def __init__(self, samples: int = SAMPLES) -> None:
        self.rate = 1.0  # peer s per local s
        self._first: tuple[float, float] | None = None  # (remote s, local s)
        self._bounds: deque[tuple[float, float]] = deque(maxlen=samples)  # (local s, remote s)
        self._rtt_s: deque[float] = deque(maxlen=8)
        self._cache: tuple[float, float] = (float("nan"), 0.0)

    @property
    def known(self) -> bool:
        return bool(self._bounds)

    def stamped(self, remote_s: float, local_s: float) -> None:
        """A frame stamped ``remote_s`` in the peer's clock arrived at ``local_s``."""
        if (self._first is None or remote_s < self._first[0]
                or remote_s < self.now(local_s) - REBOOT_BACK_S):
            self._first = (remote_s, local_s)  # first, or the peer rebooted
            self._bounds.clear()
            self._rtt_s.clear()
        elif local_s - self._first[1] > RATE_AFTER_S:
            self.rate = (remote_s - self._first[0]) / (local_s - self._first[1])
        self._bounds.append((local_s, remote_s))
        self._cache = (float("nan"), 0.0)

    def exchange(self, remote_s: float, sent_local_s: float, received_local_s: float) -> None:
        """A round trip: sent at ``sent_local_s``, answered with the peer's ``remote_s``,
        received at ``received_local_s``. Kept when its round trip is near the least seen
        recently (a reply that waited in a queue says little about the clock), and only when
        it agrees with the stamps to ``AGREE_S`` (a peer answering in another clock, e.g. Unix
        time, is ignored: the stamps alone then bound its clock)."""
        rtt = received_local_s - sent_local_s
        if rtt < 0 or self._first is None or remote_s < self._first[0]:
            return
        mid = 0.5 * (sent_local_s + received_local_s)
        if abs(remote_s - self.now(mid)) > AGREE_S:
            return
        self._rtt_s.append(rtt)
        if rtt <= 1.5 * min(self._rtt_s) + 1e-3:
            self._bounds.append((mid, remote_s))
            self._cache = (float("nan"), 0.0)

    def now(self, local_s: float) -> float:
        """The peer's clock at ``local_s`` [s of the peer's clock]; 0 before any stamp."""
        if not self._bounds:
            return 0.0
        if self._cache[0] != local_s:
            r = self.rate
            self._cache = (local_s, max(tb + r * (local_s - w) for w, tb in self._bounds))
        return self._cache[1]
