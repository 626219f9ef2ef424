"""The live stream: fleet state to every WebSocket client at up to ``live_hz``.

The state is serialised once per tick and offered to each client's *slot*, which keeps only
the newest: a client that reads slowly (or not at all) skips states (counted in ``dropped``)
and never holds up the others, because each client is served by its own task.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time

from fastapi import WebSocket, WebSocketDisconnect

from gcs.server.schemas import LiveState
from wire.loop import ticks


class Client:
    def __init__(self) -> None:
        self.slot: str | None = None
        self.ready = asyncio.Event()
        self.sent = 0
        self.dropped = 0

    def offer(self, payload: str) -> None:
        if self.slot is not None:
            self.dropped += 1
        self.slot = payload
        self.ready.set()


class LiveHub:
    def __init__(self) -> None:
        self.clients: set[Client] = set()
        self.ticks = 0

    def state(self, app_state) -> str:
        """What the views show: the live station, or the replay being shown, whose time is
        the recording's (``t_unix_s`` from the tlog's stamps, ``replay`` its position)."""
        player, manager = getattr(app_state, "player", None), app_state.manager
        if player is None:
            station = app_state.station
            snap = station.snapshot()
            snap.update(t_unix_s=time.time(), revision=manager.revision,
                        pending=sorted(manager.pending), replay=None)
        else:
            station = player.station
            snap = station.snapshot(player.now_s)
            snap.update(t_unix_s=(player.replay.t0_unix_s or 0.0) + player.now_s,
                        revision="replay", pending=[], replay=player.state())
        snap.update(alerts=station.alert_board.shown(), config_name=station.cfg.name,
                    events=station.fleet.events_total)
        return LiveState.model_validate(snap).model_dump_json()

    def publish(self, payload: str) -> None:
        self.ticks += 1
        for c in self.clients:
            c.offer(payload)

    async def run(self, app_state, hz: float, stop: asyncio.Event) -> None:
        """Publish on a fixed schedule (tick k at start + k / hz): building the state takes
        time, and sleeping a whole period after it would run slower than ``hz``."""
        async for _ in ticks(hz, stop):
            if self.clients:
                self.publish(self.state(app_state))

    async def serve(self, ws: WebSocket) -> None:
        client = Client()
        self.clients.add(client)

        async def reader() -> None:  # notices the close; what clients send is ignored
            with contextlib.suppress(WebSocketDisconnect):
                while True:
                    await ws.receive_text()

        watch = asyncio.create_task(reader())
        try:
            while not watch.done():
                waiter = asyncio.create_task(client.ready.wait())
                done, _ = await asyncio.wait({waiter, watch}, return_when=asyncio.FIRST_COMPLETED)
                if watch in done:
                    waiter.cancel()
                    break
                client.ready.clear()
                payload, client.slot = client.slot, None
                if payload is not None:
                    await ws.send_text(payload)
                    client.sent += 1
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            watch.cancel()
            self.clients.discard(client)


def clean(value):
    """Plain JSON data: NaN and infinities (no JSON form) become null, tuples lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set)):
        return [clean(v) for v in value]
    return value
