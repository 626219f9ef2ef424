"""The signing holes of issue 14, each over real sockets against the station (and a TCP link):
a replay from a new address or a new connection, one forged frame locking a stream out,
stamps falling behind the clock, and the replay table surviving a restart. Each failed on the
code before ``wire.signing``."""

import asyncio
import time

from formation.config import load_config
from gcs.core.alerts import alerts
from gcs.core.station import Station
from tests import CONFIGS
from tests.gcs.core.test_station_links import hb, udp, with_station
from wire.codec import Codec, signing_key
from wire.links import StreamLink
from wire.signing import SigningState, signing_timestamp
from wire.urls import parse_link

CFG = load_config(CONFIGS / "delta_3.yaml")
SECRET = "formation flight test"
KEY = signing_key(SECRET)


def _drone(sysid: int, key: bytes = KEY, clock=time.time) -> Codec:
    c = Codec(sysid, 1)
    c.enable_signing(SigningState(key, clock), clock())
    return c


def _station(tmp_path) -> Station:
    keyfile = tmp_path / "key"
    keyfile.write_text(SECRET + "\n")
    return Station(CFG, [f"udpin:127.0.0.1:0?signing={keyfile}"], state_dir=tmp_path)


async def _settle(cond, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < end:
        await asyncio.sleep(0.02)


def test_frames_replayed_from_new_addresses_are_refused(tmp_path):
    station = _station(tmp_path)
    drone, sock = _drone(3), udp()
    frames = [drone.encode(hb()) for _ in range(20)]

    async def body():
        addr = station.links[0].bound
        for f in frames:
            sock.sendto(f, addr)
        await _settle(lambda: 3 in station.vehicles and station.vehicles[3].messages_in == 20)
        await asyncio.sleep(0.5)
        thieves = [udp() for _ in range(5)]  # the capture, resent from five other ports
        for t in thieves:
            for f in frames:
                t.sendto(f, addr)
        await _settle(lambda: station.links[0].stats.refused_signature >= 100)
        for t in thieves:
            t.close()

    asyncio.run(with_station(station, body))
    sock.close()
    v = station.vehicles[3]
    assert v.messages_in == 20 and len(v.routes) == 1 and v.conflict is None
    assert station.links[0].signing.refused["replayed"] == 100
    assert not [e for e in station.fleet.events if e[0] == "conflict"]
    (alert,) = [a for a in alerts(station) if a["kind"] == "refused_frames"]
    assert f"forged or replayed frames on link {station.links[0].name} from 127.0.0.1:" \
        in alert["text"] and "100 replayed" in alert["text"]
    assert "refused 100" in station.status_line(1.0)


def test_one_forged_frame_far_ahead_does_not_lock_a_stream_out(tmp_path):
    station = _station(tmp_path)
    forger = _drone(3, signing_key("not the key"), clock=lambda: time.time() + 3600.0)
    drone, sock = _drone(3), udp()

    async def body():
        addr = station.links[0].bound
        for _ in range(3):  # drone 3 is heard: its address is an established peer
            sock.sendto(drone.encode(hb()), addr)
        await _settle(lambda: 3 in station.vehicles and station.vehicles[3].messages_in == 3)
        sock.sendto(forger.encode(hb()), addr)  # wrong key, an hour ahead, stream (0, 3, 1)
        await _settle(lambda: station.links[0].stats.refused_signature >= 1)
        for _ in range(5):
            sock.sendto(drone.encode(hb()), addr)
        await _settle(lambda: station.vehicles[3].messages_in == 8)

    asyncio.run(with_station(station, body))
    sock.close()
    assert station.vehicles[3].messages_in == 8  # every genuine frame after it accepted
    assert station.links[0].signing.refused == {"bad_signature": 1, "replayed": 0,
                                                "too_old": 0}


def test_stamps_track_the_clock_so_a_fresh_listener_accepts_a_long_flight():
    now = [1_765_000_000.0]
    tx = _drone(3, clock=lambda: now[0])
    for _ in range(3880):  # 75 s of frames at ~50 Hz: the old codec added 10 us a frame
        tx.encode(hb())
    now[0] += 89.0
    frame = tx.encode(hb())
    stamp = int.from_bytes(frame[-12:-6], "little")
    assert stamp >= signing_timestamp(now[0])
    rx = Codec(255, 190)
    rx.enable_signing(SigningState(KEY, lambda: now[0]), now[0])  # a listener started now
    assert len(rx.decode(frame)) == 1


def test_the_replay_table_survives_a_station_restart(tmp_path):
    drone, sock = _drone(3), udp()
    frames = [drone.encode(hb()) for _ in range(10)]

    def fly(sent):
        station = _station(tmp_path)

        async def body():
            for f in sent:
                sock.sendto(f, station.links[0].bound)
            await _settle(lambda: station.links[0].stats.frames_in
                          + station.links[0].stats.refused_signature >= len(sent))
        asyncio.run(with_station(station, body))
        return station

    first = fly(frames)
    assert first.vehicles[3].messages_in == 10
    second = fly(frames)  # the same capture, after the restart (same state_dir)
    sock.close()
    assert 3 not in second.vehicles and second.links[0].signing.refused["replayed"] == 10


def test_a_tcp_link_refuses_a_replay_on_its_next_connection(tmp_path):
    keyfile = tmp_path / "key"
    keyfile.write_text(SECRET + "\n")
    drone = _drone(4)
    frames = [drone.encode(hb()) for _ in range(5)]
    got = []

    async def run():
        sessions = []

        async def vehicle(reader, writer):  # each connection sends the same capture
            sessions.append(writer)
            writer.write(b"".join(frames))
            await writer.drain()
            await asyncio.sleep(0.2)
            writer.close()

        server = await asyncio.start_server(vehicle, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        link = StreamLink(parse_link(f"tcp:127.0.0.1:{port}?signing={keyfile}"),
                          lambda msg, *_: got.append(msg.get_seq()), 255, 190)
        await link.open()
        await _settle(lambda: len(sessions) >= 2 and link.stats.refused_signature >= 5,
                      timeout_s=10.0)
        link.close()
        server.close()
        return link

    link = asyncio.run(run())
    assert got == [0, 1, 2, 3, 4]  # once, on the first connection only
    assert link.signing.refused["replayed"] >= 5
