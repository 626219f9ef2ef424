"""The station over several real links: signing, redundant links, sysid conflicts, forwarding,
and a fuzzed link that must neither crash nor invent vehicles."""

import asyncio
import json
import random
import socket
import time

import pytest

from formation.config import load_config
from gcs.core.linkset import SIGNING_STATE
from gcs.core.station import Station
from sim.swarm import Swarm, build_drones
from tests import CONFIGS
from wire import formation_dialect as mavlink
from wire.codec import Codec, signing_key
from wire.messages import AGENT_COMPID, Flags, FormationStatus

CFG = load_config(CONFIGS / "delta_3.yaml")  # drones 1, 2, 3; edges 1-2, 2-3


def hb():
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING,
                                             mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3)


def status(ms):
    """An engaged drone's FORMATION_STATUS (the station relays only drones in the formation)."""
    return FormationStatus(ms, 0, 10.0, 9.0, 8.0, 0.0, 0.0, 0.0, 0.0, 8.0,
                           flags=Flags.ENGAGED).to_message()


def udp():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


async def with_station(station, body):
    await station.start()
    stop = asyncio.Event()
    task = asyncio.create_task(station.run(stop))
    try:
        return await body()
    finally:
        stop.set()
        await task
        station.close()


def test_signed_link_accepts_only_valid_signatures_and_persists_timestamps(tmp_path):
    keyfile = tmp_path / "key"
    keyfile.write_text("formation flight test\n")
    key = signing_key("formation flight test")
    url = f"udpin:127.0.0.1:0?signing={keyfile}&allow_unsigned=109"

    def run_once():
        station = Station(CFG, [url], state_dir=tmp_path)
        good, bad, plain = Codec(1, 1), Codec(2, 1), Codec(3, 1)
        good.enable_signing(key, time.time())
        bad.enable_signing(signing_key("another key"), time.time())
        sock = udp()

        async def body():
            addr = station.links[0].bound
            for _ in range(5):
                for c in (good, bad, plain):
                    sock.sendto(c.encode(hb()), addr)
                radio = mavlink.MAVLink_radio_status_message(200, 190, 0, 80, 70, 0, 0)
                sock.sendto(plain.encode(radio), addr)  # allowed unsigned: a modem's report
                await asyncio.sleep(0.05)
            await asyncio.sleep(1.2)  # the station heartbeats once a second
            replies = []
            while True:
                try:
                    replies.append(sock.recv(500))
                except BlockingIOError:
                    break
            return replies

        replies = asyncio.run(with_station(station, body))
        sock.close()
        return station, replies

    station, replies = run_once()
    assert sorted(station.vehicles) == [1, 3]  # 3 only through its allowed RADIO_STATUS
    assert station.vehicles[3].messages_in == 5
    assert station.links[0].stats.refused_signature == 5 + 5  # wrong key, unsigned
    verifier = Codec(1, 1)
    verifier.enable_signing(key, time.time())
    assert [m.get_type() for r in replies for m in verifier.decode(r)][:1] == ["HEARTBEAT"]
    stamps = json.loads((tmp_path / SIGNING_STATE).read_text())
    first = stamps[station.links[0].name]["timestamp"]
    assert first > 0
    assert "0,1,1" in stamps[station.links[0].name]["streams"]  # the replay table, per stream
    station2, _ = run_once()
    again = json.loads((tmp_path / SIGNING_STATE).read_text())[station2.links[0].name]
    assert again["timestamp"] > first


def test_redundant_links_are_merged_and_copies_dropped():
    station = Station(CFG, ["udpin:127.0.0.1:0", "udpin:127.0.0.1:0?budget_Bps=100000"])
    drone = Codec(1, 1)
    a, b = udp(), udp()

    async def body():
        for k in range(120):  # 2.4 s: one vehicle heard on both links, same frames
            frame = drone.encode(hb() if k % 10 == 0 else status(k * 20))
            a.sendto(frame, station.links[0].bound)
            if k % 4:  # the second link drops a quarter
                b.sendto(frame, station.links[1].bound)
            await asyncio.sleep(0.02)
        await asyncio.sleep(0.1)

    asyncio.run(with_station(station, body))
    a.close(), b.close()
    v = station.vehicles[1]
    assert len(v.routes) == 2 and v.redundant and v.conflict is None
    assert v.messages_in == 120  # each frame handled once
    assert sum(r.copies for r in v.routes.values()) == 90
    assert station.links[1].stats.loss_pct(1) == pytest.approx(25, abs=2)
    assert any(kind == "redundant" for kind, *_ in station.fleet.events)


def test_two_vehicles_claiming_one_sysid_are_a_conflict_and_not_relayed():
    station = Station(CFG, ["udpin:127.0.0.1:0"])
    one, other, three = Codec(2, AGENT_COMPID), Codec(2, AGENT_COMPID), Codec(3, AGENT_COMPID)
    a, b, c = udp(), udp(), udp()

    async def body():
        addr = station.links[0].bound
        for k in range(150):
            a.sendto(one.encode(status(k * 20)), addr)
            b.sendto(other.encode(status(50_000 + k * 20)), addr)  # another aircraft
            c.sendto(three.encode(status(k * 20)), addr)
            await asyncio.sleep(0.02)
        got = []
        while True:
            try:
                got += Codec(3, 1).decode(c.recv(500))
            except BlockingIOError:
                return got

    got = asyncio.run(with_station(station, body))
    for s in (a, b, c):
        s.close()
    v = station.vehicles[2]
    assert v.conflict is not None and not v.redundant
    assert any(kind == "conflict" and sysid == 2 for kind, sysid, _ in station.fleet.events)
    # once in conflict, drone 3 hears nothing of 2 (it may have before the verdict)
    late = [m for m in got if m.get_type() == "FORMATION_NEIGHBOR"]
    assert all(m.neighbor_sysid == 2 for m in late)
    assert station.relay.once(time.monotonic()) == 0  # nothing usable: 1 unheard, 2 in conflict


def test_forward_outputs_get_every_vehicle_frame_byte_for_byte():
    qgc = udp()
    port = qgc.getsockname()[1]
    station = Station(CFG, ["udpin:127.0.0.1:0"], forwards=[f"udpout:127.0.0.1:{port}"])
    drone, sock = Codec(1, 1), udp()
    sent = []

    async def body():
        for k in range(20):
            frame = drone.encode(status(k * 100))
            sent.append(frame)
            sock.sendto(frame, station.links[0].bound)
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.2)
        got = []
        while True:
            try:
                got.append(qgc.recv(500))
            except BlockingIOError:
                return got

    got = asyncio.run(with_station(station, body))
    qgc.close(), sock.close()
    assert [g for g in got if g in sent] == sent  # in order, unchanged
    assert all(Codec(9, 9).decode(g) for g in got)  # the rest: the station's own heartbeats


def test_a_fuzzed_link_never_crashes_or_invents_vehicles():
    station = Station(CFG, ["udpin:127.0.0.1:0"])
    rng = random.Random(7)
    drone = Codec(1, 1)
    valid = [drone.encode(status(k)) for k in range(200)]
    sock = udp()

    def mangled():
        f = bytearray(rng.choice(valid))
        kind = rng.randrange(4)
        if kind == 0:  # truncated
            return bytes(f[: rng.randrange(1, len(f))])
        if kind == 1:  # flipped bytes (header, ids, payload or checksum)
            for _ in range(rng.randrange(1, 4)):
                f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)
            return bytes(f)
        if kind == 2:  # random bytes starting with the v2 magic
            return b"\xfd" + rng.randbytes(rng.randrange(0, 80))
        return rng.randbytes(rng.randrange(1, 300))

    async def body():
        addr, st = station.links[0].bound, station.links[0].stats
        sent = 0
        for k in range(100_000):
            sent += sock.sendto(mangled(), addr)
            if k % 500 == 0:
                sent += sock.sendto(drone.encode(hb()), addr)  # the real vehicle keeps talking
            if k % 100 == 99:  # let the station drain its socket: no drops in the kernel
                end = time.monotonic() + 5.0
                while st.bytes_in < sent:
                    assert time.monotonic() < end, "the station stopped reading its socket"
                    await asyncio.sleep(0.0005)
        await asyncio.sleep(0.1)

    asyncio.run(with_station(station, body))
    sock.close()
    st = station.links[0].stats
    assert st.bad_frames + st.unknown_ids > 25_000
    assert station.vehicles[1].messages_in >= 0.95 * 200  # garbage never eats a good frame
    # a flipped bit may turn a frame into another valid-looking one only if the CRC agrees:
    # never with a new sysid (the CRC covers the header)
    assert set(station.vehicles) == {1}
    assert station.vehicles[1].heartbeat_wall_s is not None


def test_a_signed_swarm_flies_through_a_signed_link_and_an_unsigned_one_is_refused(tmp_path):
    keyfile = tmp_path / "key"
    keyfile.write_text("0123456789abcdef" * 4)  # 64 hex digits: the key itself

    def fly(key):
        station = Station(CFG, [f"udpin:127.0.0.1:0?signing={keyfile}"])

        async def body():
            swarm = Swarm(build_drones(CFG, 0), CFG.sim.dt_s, signing_key=key)
            await swarm.run(station.links[0].bound, 8.0, speedup=4.0)
            return swarm

        return station, asyncio.run(with_station(station, body))

    station, swarm = fly(bytes.fromhex("0123456789abcdef" * 4))
    assert sorted(station.vehicles) == [1, 2, 3]
    assert station.links[0].stats.refused_signature == 0
    assert all(d.agent.heard for d in swarm.drones)  # the relay reached them, signed
    station, _ = fly(None)
    assert station.vehicles == {} and station.links[0].stats.refused_signature > 100


def test_the_relay_keeps_to_a_link_budget_and_thins_every_edge_alike():
    budget = 1000.0  # B/s: a 57 600-baud radio's relay share would be 2 880
    station = Station(CFG, [f"udpin:127.0.0.1:0?budget_Bps={budget:g}"], relay_hz=10.0)
    codecs = {i: Codec(i, AGENT_COMPID) for i in (1, 2, 3)}
    socks = {i: udp() for i in (1, 2, 3)}
    heard = {i: [] for i in (1, 2, 3)}
    elapsed = {}

    async def body():
        addr = station.links[0].bound
        for k in range(150):  # 3 s when the machine keeps up
            for i in (1, 2, 3):
                socks[i].sendto(codecs[i].encode(status(k * 20)), addr)
                while True:
                    try:
                        heard[i] += Codec(i, 1).decode(socks[i].recv(500))
                    except BlockingIOError:
                        break
            await asyncio.sleep(0.02)

    t0 = time.monotonic()  # the budget's window is the station's whole run, from its start
    asyncio.run(with_station(station, body))  # to its stop: it may relay before and after body
    elapsed["s"] = time.monotonic() - t0
    for i, s in socks.items():  # what the station relayed after the body's last read counts
        while True:  # too (it was missed, and read as an edge thinned more: 17 against 13)
            try:
                heard[i] += Codec(i, 1).decode(s.recv(500))
            except BlockingIOError:
                break
        s.close()
    pairs = {}
    for i, msgs in heard.items():
        for m in msgs:
            if m.get_type() == "FORMATION_NEIGHBOR":
                pairs[(i, m.neighbor_sysid)] = pairs.get((i, m.neighbor_sysid), 0) + 1
    sent = sum(pairs.values())
    # 4 directed edges at 10 Hz for 3 s would be 120 messages of 64 B (~2.6 kB/s)
    assert station.relay.skipped > 0 and station.links[0].stats.over_budget > 0
    # the budget is a rate over station monotonic time: the station's run (3 s, longer on a
    # loaded machine) plus one second of burst. Measured over the body alone, under load the
    # station's relay rounds before and after it read as 4 032 B against 4 000 (issue 14)
    assert sent * 64 <= budget * elapsed["s"] + budget
    assert len(pairs) == 2 * len(station.edges)
    assert max(pairs.values()) - min(pairs.values()) <= 3  # every edge thinned alike


def test_statustext_floods_and_endless_chunks_are_bounded_and_sysid_0_is_never_a_drone():
    """1 500 texts from an unregistered sysid became 946 event lines; a chunked text that never
    ends grew without bound; sysid 0 (broadcast) was registered as a vehicle."""
    from gcs.core.statustext import MAX_CHUNKS, MAX_PENDING

    station = Station(CFG, ["udpin:127.0.0.1:0"])
    flood, chunks, zero = Codec(77, 1), Codec(78, 1), Codec(0, 1)
    sock = udp()

    def text(s, i=0, seq=0):
        return mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, s.encode(), i, seq)

    async def body():
        addr = station.links[0].bound
        for k in range(1500):  # ~1 s
            sock.sendto(flood.encode(text(f"flood {k}")), addr)
            if k % 50 == 0:
                await asyncio.sleep(0.03)
        for k in range(5000):  # 50-byte chunks with no end, over ten text ids
            sock.sendto(chunks.encode(text("x" * 50, 1 + k % 10, k % 256)), addr)
            if k % 100 == 0:
                await asyncio.sleep(0.005)
        sock.sendto(zero.encode(hb()), addr)
        sock.sendto(zero.encode(text("I am everyone")), addr)
        await asyncio.sleep(2.2)  # the housekeeping says how many were dropped

    asyncio.run(with_station(station, body))
    sock.close()
    kinds = [(kind, sysid) for kind, sysid, _ in station.fleet.events]
    shown = kinds.count(("statustext", 77))
    assert 10 <= shown <= 40, shown  # a burst, then the rate; never 1 500
    assert ("statustext_dropped", 77) in kinds
    assert station.texts.dropped_total + shown + kinds.count(("statustext", 78)) >= 1500
    assert station.texts.pending_chunks <= MAX_CHUNKS * MAX_PENDING
    assert 0 not in station.vehicles and station.fleet.sysid_zero == 2


def test_a_listener_answers_only_sources_that_sent_a_valid_frame(monkeypatch):
    """Garbage from spoofed sources got HEARTBEATs back (a reflector: 3 000 sources, 7 000
    HEARTBEATs in 3 s); a listener keeps a bounded number of peers."""
    import wire.links

    monkeypatch.setattr(wire.links, "MAX_PEERS", 6)
    station = Station(CFG, ["udpin:127.0.0.1:0"])
    garbage = [udp() for _ in range(200)]
    good = [udp() for _ in range(8)]
    back = {"garbage": 0, "good": [0] * len(good)}

    async def body():
        addr = station.links[0].bound
        for s in garbage:
            s.sendto(b"\xfd\x09" + bytes(40), addr)  # a v2 magic, then nonsense
        for _ in range(25):  # 2.5 s: two or three rounds of heartbeats
            for i, s in enumerate(good):
                s.sendto(Codec(100 + i, 1).encode(hb()), addr)
            await asyncio.sleep(0.1)
            for s in garbage:
                while True:
                    try:
                        s.recv(500)
                        back["garbage"] += 1
                    except BlockingIOError:
                        break
            for i, s in enumerate(good):
                while True:
                    try:
                        s.recv(500)
                        back["good"][i] += 1
                    except BlockingIOError:
                        break

    asyncio.run(with_station(station, body))
    for s in garbage + good:
        s.close()
    link = station.links[0]
    assert back["garbage"] == 0  # nothing reflected
    assert link.stats.bad_frames >= 200
    assert sum(1 for n in back["good"] if n > 0) == 6 == len(link.peers)  # the first six
    assert link.stats.refused_peers > 0


def test_a_spoofed_status_with_an_impossible_jump_is_refused_and_alerted():
    """On an unsigned link anyone can claim a drone: x_bar = 654 321 m was relayed to the real
    drone's neighbours at 4 Hz."""
    from gcs.core.alerts import alerts

    station = Station(CFG, ["udpin:127.0.0.1:0"], relay_hz=10.0)
    real = {i: (udp(), Codec(i, AGENT_COMPID)) for i in (1, 2)}
    spoof_sock, spoof = udp(), Codec(1, AGENT_COMPID)
    heard = []

    def moving(ms, x_bar):
        return FormationStatus(ms, 0, x_bar, x_bar, 8.0, 0.0, 0.0, 0.0, 0.0, 8.0,
                               flags=Flags.ENGAGED).to_message()

    async def body():
        addr = station.links[0].bound
        for k in range(60):  # 3 s at 20 Hz, both drones at 8 m/s
            ms = 1000 + 50 * k
            for i, (s, c) in real.items():
                s.sendto(c.encode(moving(ms, 100.0 * i + 8.0 * ms / 1000)), addr)
            if k >= 20:  # a second in, someone claims drone 1
                spoof_sock.sendto(spoof.encode(moving(ms + 10, 654_321.0)), addr)
            s2 = real[2][0]
            while True:
                try:
                    heard.extend(m for m in Codec(2, 1).decode(s2.recv(500))
                                 if m.get_type() == "FORMATION_NEIGHBOR")
                except BlockingIOError:
                    break
            await asyncio.sleep(0.05)
        heard.append(alerts(station))

    asyncio.run(with_station(station, body))
    for s, _ in real.values():
        s.close()
    spoof_sock.close()
    live_alerts = heard.pop()
    about_1 = [m.x_bar for m in heard if m.neighbor_sysid == 1]
    assert about_1 and max(about_1) < 1000.0  # never relayed
    assert station.vehicles[1].refused_status >= 30
    assert any(a["kind"] == "implausible" and a["sysid"] == 1 for a in live_alerts)
    assert any(k == "implausible" and i == 1 for k, i, _ in station.fleet.events)
