"""The station's state as plain data: links, vehicles (with a stock drone's autopilot, mode,
armed state and whether its agent is in control), monitor state, edges. One function, read by
the API, the live stream, status files and tests."""

from __future__ import annotations

from wire.messages import Flags


def snapshot(station, now: float) -> dict:
    links = [{
        "name": link.describe(), "up": link.up, "error": link.error, "signed": link.signed,
        "forward": link in station.forwards, "peers": len(link.peers),
        "frames_in": link.stats.frames_in, "bytes_in": link.stats.bytes_in,
        "frames_out": link.stats.frames_out, "bytes_out": link.stats.bytes_out,
        "loss_pct": link.stats.loss_pct(), "bad_frames": link.stats.bad_frames,
        "unknown_ids": link.stats.unknown_ids,
        "refused_signature": link.stats.refused_signature,
        "refused_by_cause": dict(link.signing.refused) if link.signing else {},
        "over_budget": link.stats.over_budget, "send_errors": link.stats.send_errors,
        "rate_in_hz": link.stats.rate_in_hz, "rate_out_hz": link.stats.rate_out_hz,
        "budget_Bps": link.budget.rate, "faults_dropped": link.faults.dropped,
    } for link in station.links + station.forwards]
    vehicles = []
    for v in sorted(station.vehicles.values(), key=lambda v: v.sysid):
        route = v.primary(now)
        s, tr = v.status, station.monitor.tracks.get(v.sysid)
        vehicles.append({
            "sysid": v.sysid, "in_config": v.in_config, "lost": v.lost,
            "rejoins": v.rejoins, "redundant": v.redundant, "conflict": v.conflict,
            "link": route.name if route else None,
            "routes": [r.name for r in v.routes.values()],
            "heartbeat_age_s": None if v.heartbeat_wall_s is None
            else now - v.heartbeat_wall_s,
            "last_seen_age_s": now - v.last_wall_s, "messages_in": v.messages_in,
            "bytes_in": v.bytes_in, "messages_out": v.messages_out, "rate_hz": v.rate_hz,
            "loss_pct": route.link.stats.loss_pct(v.sysid) if route else 0.0,
            "clock_rate": v.clock_rate, "rtt_ms": v.one_way_s * 2000,
            "telemetry": dict(v.telemetry), "heartbeat": dict(v.heartbeat),
            "status": None if s is None else dict(vars(s)),
            "stock": bool(s is not None and s.flags & Flags.STOCK_AUTOPILOT),
            "in_control": None if s is None or not s.flags & Flags.STOCK_AUTOPILOT
            else bool(s.flags & Flags.IN_CONTROL),
            "ground": None if tr is None else {"x_m": tr.x_m, "phi_m": tr.phi_m,
                                               "x_bar_m": tr.x_bar_m},
        })
    ground = [{"sysid": g.sysid, "compid": g.compid, "link": g.link,
               "last_seen_age_s": now - g.last_s, "frames": g.frames}
              for g in sorted(station.fleet.ground_stations.values(),
                              key=lambda g: (g.sysid, g.compid))]
    return {"links": links, "vehicles": vehicles, "ground_stations": ground,
            "state": station.monitor.state,
            "max_gap_m": station.max_gap_m(), "relayed": station.relayed,
            "flight_s": station.history.flight_s,
            "edges": [{"a": a, "b": b, "error_m": station.monitor.edge_error_m.get((a, b))}
                      for a, b in station.edges]}
