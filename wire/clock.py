"""A peer's clock seen from here: its time now, from the stamps of what it sent.

Two clocks meet on every link: the peer's own (a drone's time_boot_ms, which runs at the
simulation's speedup under SITL or a simulated swarm) and this side's monotonic clock
(``local_s``). Ages that cross the link must be taken in the peer's clock; converting a
wall-clock latency at a fixed rate of 1 is what made a flight's result depend on the speedup.

Every frame stamped ``remote_s`` that arrives at ``local_s`` bounds the peer's clock from below
(it was at least ``remote_s`` then: transit and queueing are never negative). The rate is
measured over everything since the first stamp. The estimate is the tightest bound among the
arrivals of the last ``span_s`` (local; ``SPAN_S`` unless asked), each advanced at that rate,
so a frame that waited in a socket while this side was busy does not make the peer look young.

The span is short on purpose: a peer's clock need not run at a steady rate. SITL or a swarm
under ``--speedup`` on a loaded machine stalls and resumes, and a bound advanced at the average
rate across a stall runs ahead of the peer by the stall times the rate. With a 3 s window, on
this machine with two CPU hogs, the station put every drone ~80 ms (p95 240 ms) ahead of its
clock and judged its stamps seconds back: "rebooted", its rate measured again from a second of
stamps, and the formation failed. With 0.1 s: ~14 ms, no restarts, converged as the batch run.

A TIMESYNC round trip (``exchange``) reads the peer's clock at the round trip's midpoint; the
reading minus the stamps' estimate there is the least one-way latency the stamps miss (where
the link is symmetric), kept as ``latency_s`` and added to the estimate. A stamp more than
``REBOOT_BACK_S`` behind the newest one (never behind an extrapolation) means the peer
rebooted: it starts again.

Arrivals are the kernel's (``arrival_s``): a datagram's local time is when it reached this
host, not when this side's loop got round to reading it. Stamped when read, every value that
waited for the loop looked younger than it was by the wait; on one loop hosting three stock
agents, their autopilots and a station at 4x (arduplane_3), ~1 ms of wall time is 4 ms of drone
time, and the rearmost estimate each drone used sat 0.04-0.14 m behind the rear's own x_bar,
spread 0.14-0.18 m (a drone closing on that falls behind the rear and takes its role). With the
kernel's stamps: 0.02-0.09 m ahead, spread 0.015-0.08 m. Stream links (TCP, serial) have no
per-datagram stamp and keep the time they are read.
"""

from __future__ import annotations

import socket
import struct
import sys
import time
from collections import deque

try:
    import fcntl
    import termios
except ImportError:  # not a Unix: arrivals keep the time they are read
    fcntl = termios = None

SAMPLES = 30  # recent bounds kept at most
SPAN_S = 0.1  # local s of arrivals whose bounds count (longer: a peer's stall runs ahead)
RATE_AFTER_S = 0.5  # local seconds of stamps before the rate is measured
REBOOT_BACK_S = 2.0  # farther back than any reordering: the peer's clock restarted
AGREE_S = 1.0  # a round trip's clock reading farther than this from the stamps' is not ours


SIOCGSTAMP = 0x8906  # Linux ioctl: kernel receive time of the last datagram read on a socket
_TIMEVAL = struct.Struct("@ll")  # struct timeval: seconds, microseconds (CLOCK_REALTIME)
MAX_QUEUED_S = 5.0  # an older kernel stamp (or one ahead of the wall clock) is not believed
_KERNEL_STAMPS = fcntl is not None and sys.platform == "linux"  # SIOCGSTAMP is Linux's


def stamp_arrivals(sock: socket.socket) -> None:
    """Have the kernel stamp every datagram ``sock`` receives (``arrival_s``); no-op where it
    cannot (not Linux, not a datagram socket)."""
    arrival_s(sock, 0.0)  # the first SIOCGSTAMP turns stamping on (and has none to give)


def arrival_s(sock: socket.socket | None, now_s: float) -> float:
    """When the datagram just read from ``sock`` reached this host [s, local monotonic].

    The kernel's receive time (``SIOCGSTAMP``, in CLOCK_REALTIME) is carried into the monotonic
    clock by its age now, so a step of the wall clock moves it only if it falls between the
    datagram's arrival and now. ``now_s`` (monotonic, read as the datagram was taken) where the
    kernel gives none: another OS, a stream socket, stamping not yet on, or a stamp older than
    ``MAX_QUEUED_S`` or in the future (the wall clock stepped)."""
    if sock is None or not _KERNEL_STAMPS:
        return now_s
    try:
        sec, usec = _TIMEVAL.unpack(fcntl.ioctl(sock.fileno(), SIOCGSTAMP,
                                                bytes(_TIMEVAL.size)))
    except OSError:
        return now_s
    age_s = time.time() - (sec + usec * 1e-6)
    return now_s - age_s if 0.0 <= age_s <= MAX_QUEUED_S else now_s


_INT = struct.Struct("@i")  # FIONREAD's answer: bytes waiting (a datagram socket: the next one's)


def unread(sock: socket.socket | None) -> bool:
    """Whether something waits unread in ``sock``: its arrivals are newer than the last one
    read, so a silence measured from that one may be this process's lateness, not the
    peer's. False where the kernel cannot say (not Linux, no socket)."""
    if sock is None or not _KERNEL_STAMPS:
        return False
    try:
        return _INT.unpack(fcntl.ioctl(sock.fileno(), termios.FIONREAD, bytes(_INT.size)))[0] > 0
    except OSError:
        return False


class PeerClock:
    """Estimate of a peer's clock [s] at a local monotonic time [s]."""

    def __init__(self, samples: int = SAMPLES, span_s: float = SPAN_S) -> None:
        self.span_s = span_s
        self.rate = 1.0  # peer s per local s
        self.latency_s = 0.0  # peer s: the least one-way latency, from round trips
        self.restarts = 0  # the peer's clock went back: it rebooted
        self._first: tuple[float, float] | None = None  # (remote s, local s)
        self._newest = float("-inf")  # newest stamp [remote s]
        self._bounds: deque[tuple[float, float]] = deque(maxlen=samples)  # (local s, remote s)
        self._trips: deque[tuple[float, float]] = deque(maxlen=8)  # (rtt s, missed peer s)
        self._cache: tuple[float, float] = (float("nan"), 0.0)

    @property
    def known(self) -> bool:
        return bool(self._bounds)

    def stamped(self, remote_s: float, local_s: float) -> None:
        """A frame stamped ``remote_s`` in the peer's clock arrived at ``local_s``."""
        if (self._first is None or remote_s < self._first[0]
                or remote_s < self._newest - REBOOT_BACK_S):
            self.restarts += self._first is not None
            self._first = (remote_s, local_s)  # first, or the peer rebooted
            self._newest = remote_s
            self._bounds.clear()
            self._trips.clear()
            self.latency_s = 0.0
        elif local_s - self._first[1] > RATE_AFTER_S:
            self.rate = (remote_s - self._first[0]) / (local_s - self._first[1])
        self._newest = max(self._newest, remote_s)
        self._bounds.append((local_s, remote_s))
        while self._bounds[0][0] < local_s - self.span_s:
            self._bounds.popleft()
        self._cache = (float("nan"), 0.0)

    def exchange(self, remote_s: float, sent_local_s: float, received_local_s: float) -> None:
        """A round trip: sent at ``sent_local_s``, answered with the peer's ``remote_s``,
        received at ``received_local_s``. Of the last 8, the one with the least round trip
        sets ``latency_s`` (a reply that waited in a queue says little about the clock; the
        largest of several readings would be biased up by their noise), and only one that
        agrees with the stamps to ``AGREE_S`` counts (a peer answering in another clock, e.g.
        Unix time, is ignored: the stamps alone then bound its clock)."""
        rtt = received_local_s - sent_local_s
        if rtt < 0 or self._first is None or remote_s < self._first[0] or not self._bounds:
            return
        mid = 0.5 * (sent_local_s + received_local_s)
        missed = remote_s - self._stamps_now(mid)
        if abs(missed) > AGREE_S:
            return
        self._trips.append((rtt, missed))
        self.latency_s = max(min(self._trips)[1], 0.0)
        self._cache = (float("nan"), 0.0)

    def _stamps_now(self, local_s: float) -> float:
        r = self.rate
        return max(tb + r * (local_s - w) for w, tb in self._bounds)

    def now(self, local_s: float) -> float:
        """The peer's clock at ``local_s`` [s of the peer's clock]; 0 before any stamp."""
        if not self._bounds:
            return 0.0
        if self._cache[0] != local_s:
            self._cache = (local_s, self._stamps_now(local_s) + self.latency_s)
        return self._cache[1]
