"""The asyncio edges every process shares: stopping on SIGINT/SIGTERM, a fixed-rate
schedule, and a heap the garbage collector's full passes do not stall (station core, its web
views, the airborne agent and the simulated swarm use them).

Time here is the event loop's clock (``loop.time()``, monotonic wall seconds).
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import signal
from collections.abc import AsyncIterator, Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_settled = 0  # settled_heap() blocks open in this process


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


def next_tick(k: int, elapsed_s: float, hz: float, work_s: float = 0.0) -> tuple[int, float]:
    """After tick ``k``, at ``elapsed_s`` [s] since tick 0 (tick k is due at k / hz) and
    ``work_s`` [s] after tick k began: the next tick's number and how long to wait for it [s].

    A tick held up runs late rather than not at all: when the next one is already due, the
    newest due tick runs half a period after the one before began (the older ones are
    skipped, never a burst), so what tick k handed on (a state in a client's newest-only slot)
    is taken before tick k + 1 replaces it. So a loop held up by less than two periods loses
    no tick (it had lost one for any hold-up over one period). A tick whose own work outlasted
    the period is not followed early: the next runs when due, so ticks too slow for their
    rate never hold the loop back to back."""
    due = int(elapsed_s * hz)  # the newest tick due by now
    if due <= k:
        return k + 1, max((k + 1) / hz - elapsed_s, 0.0)
    if work_s * hz < 1.0:
        return due, max(0.5 / hz - work_s, 0.0)
    return due + 1, max((due + 1) / hz - elapsed_s, 0.0)


async def ticks(hz: float, stop: asyncio.Event) -> AsyncIterator[int]:
    """Tick k at ``start + k / hz`` until ``stop`` (scheduled by ``next_tick``): work done in
    a tick does not stretch the period, and a tick held up runs late, never in a burst."""
    loop = asyncio.get_running_loop()
    start, k = loop.time(), 0
    while not stop.is_set():
        began = loop.time()
        yield k
        now = loop.time()
        k, delay = next_tick(k, now - start, hz, now - began)
        with contextlib.suppress(TimeoutError):  # a zero delay still yields to the loop
            await asyncio.wait_for(stop.wait(), delay)


@contextlib.contextmanager
def settled_heap() -> Iterator[None]:
    """Keep the cyclic garbage collector's full passes short while inside: collect once, then
    freeze what exists (``gc.freeze``), so a later full pass walks only what was allocated
    since, not the whole heap (numpy, scipy, pydantic, pymavlink, the web app; a test suite).

    A full pass stops the loop: 64 ms in a stock flight's own process (three ArduPlanes, their
    agents, a station), ~150 ms in the test suite's. At 4x that is 0.25-0.6 s of a swarm's
    clock the station and the agents then saw jump, and the relayed rearmost estimates spiked
    by 2-5 m. Nested blocks share one freeze; the last to leave unfreezes."""
    global _settled
    if _settled == 0:
        gc.collect()
        gc.freeze()
    _settled += 1
    try:
        yield
    finally:
        _settled -= 1
        if _settled == 0:
            gc.unfreeze()
