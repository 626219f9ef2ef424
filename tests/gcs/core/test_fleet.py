"""The vehicle registry on its own: registration, unknown and broadcast sysids, redundant copies
dropped, lost and rejoined (in drone time), a sysid conflict, and the events' log levels."""

import asyncio
import logging
import socket
import time

from gcs.core.fleet import Fleet
from wire import formation_dialect as mavlink
from wire.clock import unread
from wire.codec import Codec
from wire.links import UdpLink
from wire.urls import parse_link


def _link(port: int) -> UdpLink:
    return UdpLink(parse_link(f"udpin:127.0.0.1:{port}"), lambda *a: None, 255, 190)


def _frames(sysid: int, n: int, first_seq: int = 0):
    """``n`` heartbeats of ``sysid`` as a receiver decodes them (real bytes, real seq/crc)."""
    tx, rx = Codec(sysid, 1), Codec(255, 190)
    tx.mav.seq = first_seq
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING,
                                           mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3)
    return [rx.decode(tx.encode(hb))[0] for _ in range(n)]


def test_vehicles_register_unknown_ones_are_flagged_and_sysid_0_is_never_one(caplog):
    fleet, link = Fleet([1, 2]), _link(14000)
    with caplog.at_level(logging.INFO, logger="gcs.core.fleet"):
        assert fleet.on_frame(_frames(1, 1)[0], link, ("127.0.0.1", 5001), 0.0).in_config
        assert not fleet.on_frame(_frames(9, 1)[0], link, ("127.0.0.1", 5009), 0.0).in_config
        assert fleet.on_frame(_frames(0, 1)[0], link, ("127.0.0.1", 5000), 0.0) is None
    assert sorted(fleet.vehicles) == [1, 9] and fleet.sysid_zero == 1
    assert [k for k, _, _ in fleet.events] == ["unknown_drone"]
    warned = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 1 and "sysid 9" in warned[0].getMessage()


def test_a_copy_on_a_redundant_link_is_dropped_and_both_links_are_routes():
    fleet, a, b = Fleet([1]), _link(14001), _link(14002)
    for k, msg in enumerate(_frames(1, 30)):
        assert fleet.on_frame(msg, a, "radio", k * 0.1) is not None
        assert fleet.on_frame(msg, b, "lte", k * 0.1 + 0.01) is None  # the same frame again
    fleet.evaluate(3.0)
    v = fleet.vehicles[1]
    assert len(v.routes) == 2 and v.redundant and v.conflict is None
    assert v.messages_in == 30


def test_two_senders_of_one_sysid_are_a_conflict_not_a_redundant_pair():
    fleet, a, b = Fleet([1]), _link(14003), _link(14004)
    one, other = _frames(1, 60), _frames(1, 60, first_seq=100)  # another sender's stream
    t = 0.0
    for second in range(3):
        for k in range(20):
            t = second + k * 0.05
            fleet.on_frame(one[second * 20 + k], a, "radio", t)
            fleet.on_frame(other[second * 20 + k], b, "spoof", t + 0.01)
        fleet.evaluate(second + 1.0)
    v = fleet.vehicles[1]
    assert v.conflict is not None and not v.redundant
    assert ("conflict", 1) in [(k, s) for k, s, _ in fleet.events]


def test_a_station_behind_reading_its_socket_counts_silence_up_to_what_it_has_read():
    # one real socket shared by two drones, with a datagram waiting unread (this loop has not
    # read it yet). Drone 1 was last heard at 10.0; what was read reaches 12.0, so its known
    # silence at 13.5 is 2 s, not 3.5: its newer frames may be waiting. Drone 2's frames keep
    # the socket behind, as a station's one udpin on a loaded machine is, yet once they are
    # read through 13.5 drone 1's silence is known and it is lost while the link is behind
    # still (a first try waited while the link was behind at all, and a killed drone of eight
    # was called lost after 6.2 s, not 3). Drone 3, silent past twice the limit, is lost
    # whatever waits.
    async def main():
        fleet = Fleet([1, 2, 3], lost_after_s=3.0)
        link = UdpLink(parse_link("udpin:127.0.0.1:0"), lambda *a: None, 255, 190)
        await link.open()
        two = _frames(2, 3)

        def hear(sysid, msg, arrival_s):
            addr = ("127.0.0.1", 5000 + sysid)
            link.received(bytes(msg.get_msgbuf()), addr, arrival_s, addr)
            fleet.on_frame(msg, link, addr, arrival_s)

        try:
            hear(3, _frames(3, 1)[0], 7.0)
            hear(1, _frames(1, 1)[0], 10.0)
            hear(2, two[0], 12.0)
            assert not unread(link.sock) and link.read_through(13.5) == 13.5
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
                tx.sendto(b"\xfd waiting", link.bound)
            deadline = time.monotonic() + 5.0
            while not unread(link.sock):  # queued by the kernel; no await, so nothing reads it
                assert time.monotonic() < deadline, "the datagram never arrived"
                time.sleep(0.001)
            assert link.read_through(13.5) == 12.0
            assert fleet.check_lost(13.5) == [3]
            hear(2, two[1], 13.0)
            assert fleet.check_lost(13.5) == []  # 3.0 s known: not past the limit
            hear(2, two[2], 13.5)
            assert unread(link.sock) and fleet.check_lost(13.6) == [1]
            while unread(link.sock):
                assert time.monotonic() < deadline, "the loop never read the datagram"
                await asyncio.sleep(0.01)
            assert fleet.check_lost(13.6) == []
        finally:
            link.close()

    asyncio.run(main())


def test_lost_after_its_drone_time_and_rejoined_when_heard_again():
    fleet, link = Fleet([1], lost_after_s=3.0), _link(14005)
    frames = _frames(1, 2)
    fleet.on_frame(frames[0], link, "k", 10.0)
    assert fleet.check_lost(12.9) == []
    assert fleet.check_lost(13.1) == [1] and fleet.vehicles[1].lost
    assert fleet.check_lost(20.0) == []  # once
    fleet.on_frame(frames[1], link, "k", 21.0)
    v = fleet.vehicles[1]
    assert not v.lost and v.rejoins == 1
    assert [k for k, _, _ in fleet.events] == ["lost", "rejoined"]
