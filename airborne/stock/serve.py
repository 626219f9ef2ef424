"""Running stock-autopilot agents: ``fgcs agent`` (one agent as its own process, a line a
second) and the agents a station hosts in-process for a config's stock drones."""

from __future__ import annotations

import asyncio
import contextlib
import time

from airborne.stock.agent import StockAgent
from formation.config import FormationConfig
from wire.loop import settled_heap, stop_on_signals


def hosted(cfg: FormationConfig, station_addr: tuple[str, int]) -> list[StockAgent]:
    """Agents for every drone of ``cfg`` with a stock autopilot and an ``autopilot.url``, each
    talking to the station at ``station_addr`` over loopback UDP like a separate process
    would (``fgcs station`` / ``fgcs serve`` host them in-process)."""
    host, port = station_addr
    return [StockAgent(cfg, d.id, d.autopilot.url, f"udpout:{host or '127.0.0.1'}:{port}")
            for d in cfg.drones if d.autopilot is not None and d.autopilot.url]


async def serve_agent(cfg: FormationConfig, sysid: int, autopilot_url: str, station_url: str,
                      mapping_name: str | None = None, duration_s: float | None = None,
                      out=print) -> StockAgent:
    """``fgcs agent``: one agent until SIGINT/SIGTERM (or ``duration_s``), a line a second."""
    agent = StockAgent(cfg, sysid, autopilot_url, station_url, mapping_name)
    stop = asyncio.Event()
    with stop_on_signals(stop), settled_heap():
        task = asyncio.create_task(agent.run(stop))
        out(f"agent for drone {sysid}: autopilot {agent.ap.describe()}, station "
            f"{agent.station.describe()}, {agent.mapping} mapping")
        start, said = time.monotonic(), 0
        try:
            while not stop.is_set():
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), 1.0)
                for text in agent.reports[said:]:
                    out(f"report: {text}")
                said = len(agent.reports)
                hb = agent.heartbeat
                state = ("in control" if agent.in_control else "engaged" if agent.formation.engaged
                         else "standing by")
                out(f"autopilot {'-' if hb is None else agent.mode}"
                    f"{'' if hb is None or hb['armed'] else ' disarmed'}, {state}, "
                    f"{agent.commands_sent} commands")
                if duration_s is not None and time.monotonic() - start >= duration_s:
                    stop.set()
        finally:
            stop.set()
            await task
    return agent
