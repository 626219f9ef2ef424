"""Fault injection at the link seam: loss, delay, jitter, duplication (hence reordering).

Applied to a link's outgoing datagrams, so the same consensus code is exercised under loss in
tests and shown under loss in demos. Delays are in the drones' clock (``time_scale`` converts
to wall seconds), so a 200 ms delay means the same at any ``--speedup``. Seeded: deterministic
decisions for a given sequence of sends.
"""

from __future__ import annotations

import asyncio
import random
from collections.abc import Callable
from dataclasses import dataclass, field

MAX_DELAY_S = 60.0  # longest added delay or jitter [s of drone time]


@dataclass
class Faults:
    loss: float = 0.0  # probability a datagram is dropped
    delay_s: float = 0.0  # added latency [s of drone time]
    jitter_s: float = 0.0  # uniform extra latency in [0, jitter_s] (reorders datagrams)
    duplicate: float = 0.0  # probability a datagram is sent twice
    seed: int = 0
    dropped: int = 0
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"faults.{name}: {p} is not a probability in [0, 1]")
        for name in ("delay_s", "jitter_s"):
            if not 0.0 <= getattr(self, name) <= MAX_DELAY_S:  # NaN fails this too
                raise ValueError(f"faults.{name}: {getattr(self, name)} must be >= 0 s and "
                                 f"<= {MAX_DELAY_S:g} s")
        self._rng = random.Random(self.seed)

    @property
    def active(self) -> bool:
        return bool(self.loss or self.delay_s or self.jitter_s or self.duplicate)

    def send(self, transmit: Callable[[bytes], None], data: bytes,
             time_scale: float = 1.0) -> None:
        """Transmit ``data`` through the faults (``time_scale`` = drone s per wall s)."""
        copies = 2 if self._rng.random() < self.duplicate else 1
        for _ in range(copies):
            if self._rng.random() < self.loss:
                self.dropped += 1
                continue
            delay = (self.delay_s + self._rng.uniform(0.0, self.jitter_s)) / time_scale
            if delay <= 0:
                transmit(data)
            else:
                asyncio.get_running_loop().call_later(delay, transmit, data)
