"""The link layer with real transports: UDP in/out, a TCP server, a pty as a serial port."""

import asyncio
import os
import socket
import time

import pytest

from tests.gcs.test_station_cli import free_udp_port
from wire import formation_dialect as mavlink
from wire.codec import Codec
from wire.links import REMOTE, StreamLink, UdpLink
from wire.linkstats import Budget, SeqTracker
from wire.urls import parse_link


def heartbeat():
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING,
                                             mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3)


class Sink:
    def __init__(self):
        self.got = []

    def __call__(self, msg, link, key, now_s):
        self.got.append((msg.get_type(), msg.get_srcSystem(), key))


async def until(cond, timeout_s=5.0):
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.01)


def test_sequence_gaps_count_loss_duplicates_and_wrap():
    t = SeqTracker()
    # 252 lost, 253 twice, 255 lost at the wrap, 2-4 lost, then a late 4 (reordered)
    for seq in [250, 251, 253, 253, 254, 0, 1, 5, 4]:
        t.add(seq)
    assert (t.lost, t.duplicates) == (1 + 1 + 3, 1)
    assert t.received == 8 and t.loss_pct == pytest.approx(100 * 5 / 13)


def test_budget_is_a_token_bucket_with_one_second_of_burst():
    b = Budget(1000.0)
    assert b.take(600, 0.0) and not b.take(600, 0.0)  # 1000 B of burst
    assert not b.take(600, 0.1)  # 400 + 100 refilled
    assert b.take(600, 0.2) and b.tokens == pytest.approx(0.0)
    assert Budget(None).take(10**9, 0.0)  # no budget: unlimited


def test_serial_links_get_half_the_radio_as_budget():
    assert parse_link("serial:/dev/ttyUSB0:57600").budget_Bps == pytest.approx(2880.0)
    assert parse_link("udpin:127.0.0.1:0").budget_Bps is None
    assert parse_link("udpout:127.0.0.1:9?budget_Bps=500").budget_Bps == 500.0


def test_udpin_has_a_peer_per_source_and_counts_sequence_loss():
    async def run():
        sink = Sink()
        link = UdpLink(parse_link("udpin:127.0.0.1:0"), sink, 255, 190)
        await link.open()
        a, b = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
        a.bind(("127.0.0.1", 0)), b.bind(("127.0.0.1", 0))
        ca, cb = Codec(1, 1), Codec(2, 1)
        for k in range(10):
            a.sendto(ca.encode(heartbeat()), link.bound)
            frame = cb.encode(heartbeat())
            if k % 2 == 0:  # drone 2 loses every other frame on the way
                b.sendto(frame, link.bound)
        await until(lambda: len(sink.got) == 15)
        assert link.send(heartbeat(), a.getsockname())  # back to one peer only
        a.settimeout(2.0)
        echo = Codec(1, 1).decode(a.recv(300))
        a.close(), b.close()
        link.close()
        return link, sink, echo

    link, sink, echo = asyncio.run(run())
    assert {k for _, _, k in sink.got} == set(link.peers)
    assert len(link.peers) == 2
    assert link.stats.loss_pct(1) == 0.0
    assert link.stats.loss_pct(2) == pytest.approx(100 * 4 / 9)  # 4 gaps among 9 seqs seen
    assert echo[0].get_srcSystem() == 255 and link.stats.frames_out == 1


def test_a_datagram_read_late_is_stamped_with_its_arrival_on_both_udp_kinds():
    """The loop is busy for 0.3 s after a frame arrives (a loaded companion computer, or one
    loop hosting agents, autopilots and a station at 4x): the time the sink gets is the
    kernel's arrival, so the relayed value's age counts the wait (``wire.clock.arrival_s``)."""
    async def run(url, bind):
        stamps = []
        link = UdpLink(parse_link(url), lambda m, lk, k, now_s: stamps.append(now_s), 255, 190)
        far = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        far.bind(("127.0.0.1", bind))
        await link.open()
        to = link.bound if url.startswith("udpin") else None
        if to is None:  # udpout: the far end learns the link's address from its first frame
            link.send(heartbeat())
            far.settimeout(2.0)
            _, to = far.recvfrom(300)
        before = time.monotonic()
        far.sendto(Codec(1, 1).encode(heartbeat()), to)
        after = time.monotonic()
        time.sleep(0.3)  # the loop is busy: the datagram waits in the socket
        read_from = time.monotonic()
        await until(lambda: stamps)
        far.close()
        link.close()
        return before, after, read_from, stamps[0]

    port = free_udp_port()
    for url, bind in (("udpin:127.0.0.1:0", 0), (f"udpout:127.0.0.1:{port}", port)):
        before, after, read_from, stamp = asyncio.run(run(url, bind))
        assert before - 0.001 <= stamp <= after + 0.001, (url, before, stamp, after)
        assert read_from - stamp > 0.25, url


def test_sequence_loss_skips_our_own_frames_but_not_our_autopilots():
    """A tlog replayed holds what we sent, one sequence per peer interleaved: not a stream we
    receive. An agent's link (sysid 3, compid 191) still counts its autopilot (3, 1)."""
    async def run():
        sink = Sink()
        link = UdpLink(parse_link("udpin:127.0.0.1:0"), sink, 3, 191)
        await link.open()
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        ours = [Codec(3, 191) for _ in range(3)]  # three peers' encoders, in step no more
        autopilot = Codec(3, 1)
        sent = 0
        for k in range(40):
            for c in ours[: 1 + k % 3]:
                sent += s.sendto(c.encode(heartbeat()), link.bound) > 0
            frame = autopilot.encode(heartbeat())
            if k % 4:  # the autopilot loses one frame in four
                sent += s.sendto(frame, link.bound) > 0
        await until(lambda: len(sink.got) == sent)
        s.close()
        link.close()
        return link

    link = asyncio.run(run())
    assert set(link.stats.streams) == {(3, 1)}
    assert link.stats.loss_pct() == pytest.approx(100 * 9 / 39)  # gaps among seqs 1..39


def test_a_link_keeps_its_codecs_reasons_for_damaged_frames():
    async def run():
        link = UdpLink(parse_link("udpin:127.0.0.1:0"), Sink(), 255, 190)
        await link.open()
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        good = Codec(1, 1).encode(heartbeat())
        s.sendto(good, link.bound)  # a valid frame first: the source becomes a peer
        damaged = bytearray(Codec(1, 1).encode(heartbeat()))
        damaged[-1] ^= 0xFF  # checksum
        s.sendto(bytes(damaged), link.bound)
        s.sendto(good[:7], link.bound)  # truncated
        await until(lambda: link.stats.bad_frames >= 2)
        s.close()
        link.close()
        return link.stats

    stats = asyncio.run(run())
    assert stats.bad_frames == 2 and len(stats.errors) == 2
    assert "truncated" in stats.errors[-1]


def test_udpout_sends_to_a_listener_and_hears_its_answers():
    async def run():
        listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        listener.bind(("127.0.0.1", 0))
        port = listener.getsockname()[1]
        sink = Sink()
        link = UdpLink(parse_link(f"udpout:127.0.0.1:{port}"), sink, 255, 190)
        await link.open()
        link.send(heartbeat())
        listener.settimeout(2.0)
        data, addr = listener.recvfrom(300)
        listener.sendto(Codec(7, 1).encode(heartbeat()), addr)
        await until(lambda: sink.got)
        listener.close()
        link.close()
        return data, sink

    data, sink = asyncio.run(run())
    assert Codec(7, 1).decode(data)[0].get_srcSystem() == 255
    assert sink.got == [("HEARTBEAT", 7, REMOTE)]


def test_tcp_link_reconnects_after_the_server_drops_it():
    async def run():
        sink = Sink()
        conns = []

        async def vehicle(reader, writer):  # a tcp autopilot: heartbeats, hears the station
            conns.append(writer)
            writer.write(Codec(4, 1).encode(heartbeat()))
            await writer.drain()
            data = await reader.read(300)
            conns.append(data)

        server = await asyncio.start_server(vehicle, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        link = StreamLink(parse_link(f"tcp:127.0.0.1:{port}"), sink, 255, 190)
        await link.open()
        await until(lambda: sink.got)
        link.send(heartbeat())
        await until(lambda: len(conns) == 2)
        conns[0].close()  # the vehicle side hangs up
        await until(lambda: not link.up)
        down_reason = link.error
        await until(lambda: len(sink.got) == 2, timeout_s=5.0)  # reconnected, heard again
        link.close()
        server.close()
        await server.wait_closed()
        return sink, conns, down_reason

    sink, conns, down_reason = asyncio.run(run())
    assert Codec(4, 1).decode(conns[1])[0].get_srcSystem() == 255
    assert down_reason == "closed by the far end"
    assert sink.got == [("HEARTBEAT", 4, REMOTE)] * 2


def test_tcp_link_says_why_it_cannot_connect():
    async def run():
        with socket.socket() as s:  # a port nobody listens on
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        link = StreamLink(parse_link(f"tcp:127.0.0.1:{port}"), Sink(), 255, 190)
        await link.open()
        await until(lambda: link.error is not None)
        assert not link.send(heartbeat()) or link.stats.send_errors == 1
        link.close()
        return link

    link = asyncio.run(run())
    assert "ConnectionRefusedError" in link.error and not link.up


def test_serial_link_on_a_pty_reads_split_frames_and_writes():
    master, slave = os.openpty()
    device = os.ttyname(slave)

    async def run():
        sink = Sink()
        link = StreamLink(parse_link(f"serial:{device}:57600"), sink, 255, 190)
        await link.open()
        await until(lambda: link.up)
        drone = Codec(9, 1)
        frames = b"".join(drone.encode(heartbeat()) for _ in range(5))
        for k in range(0, len(frames), 7):  # a radio delivers bytes, not frames
            os.write(master, frames[k:k + 7])
            await asyncio.sleep(0.002)
        await until(lambda: len(sink.got) == 5)
        link.send(heartbeat())
        await asyncio.sleep(0.05)
        out = os.read(master, 1000)
        link.close()
        return sink, out, link

    try:
        sink, out, link = asyncio.run(run())
    finally:
        os.close(master)
        os.close(slave)
    assert sink.got == [("HEARTBEAT", 9, REMOTE)] * 5
    assert link.stats.loss_pct() == 0.0 and link.stats.bad_frames == 0
    assert Codec(9, 1).decode(out)[0].get_srcSystem() == 255


def test_serial_link_reports_a_missing_device():
    async def run():
        link = StreamLink(parse_link("serial:/dev/fgcs-no-such-tty:57600"), Sink(), 255, 190)
        await link.open()
        await until(lambda: link.error is not None)
        link.close()
        return link

    link = asyncio.run(run())
    assert "fgcs-no-such-tty" in link.error and not link.up
