"""The asyncio edges every process shares: stopping on SIGINT/SIGTERM, and a fixed-rate
schedule (station core, its web views, the airborne agent and the simulated swarm use them).

Time here is the event loop's clock (``loop.time()``, monotonic wall seconds).
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import AsyncIterator, Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def stop_on_signals(stop: asyncio.Event) -> Iterator[asyncio.Event]:
    """Set ``stop`` on SIGINT or SIGTERM while inside (call from the running loop)."""
    loop = asyncio.get_running_loop()
    for sig in SIGNALS:
        loop.add_signal_handler(sig, stop.set)
    try:
        yield stop
    finally:
        for sig in SIGNALS:
            loop.remove_signal_handler(sig)


async def ticks(hz: float, stop: asyncio.Event) -> AsyncIterator[int]:
    """Tick k at ``start + k / hz`` until ``stop``: work done in a tick does not stretch the
    period, and a tick that falls behind skips to the next one due, never bursts."""
    loop = asyncio.get_running_loop()
    start, k = loop.time(), 0
    while not stop.is_set():
        yield k
        k += 1
        delay = start + k / hz - loop.time()
        if delay < 0:
            k = int((loop.time() - start) * hz) + 1
            delay = start + k / hz - loop.time()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(stop.wait(), delay)
