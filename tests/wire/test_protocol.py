"""The formation dialect and codec: generation, wire bytes, validation, signing, fuzzing."""

import importlib.util
import math
import random
import re

import pytest
from pymavlink.dialects.v20 import ardupilotmega as stock

from guidance.pathset import EllipseSpec, LineSpec
from wire import formation_dialect as mavlink
from wire.codec import Codec, signing_key, signing_timestamp
from wire.generate import generate
from wire.messages import (
    AGENT_COMPID,
    Assignment,
    AssignmentAck,
    Flags,
    FormationStatus,
    NeighborState,
)

STATUS = FormationStatus(123456, 7, 1234.5, 1200.25, 7.5, -1.5, 2.0, 3.25, 0.5, 7.75, 1100.0,
                         8.0, 0.25, 2, "rearmost", Flags.WINDOW_FULL | Flags.ENGAGED)
# FORMATION_STATUS from sysid 3, compid 191, seq 0: magic fd, len 0x43, msgid 0x008d68 = 36200
STATUS_FRAME = bytes.fromhex(
    "fd4300000003bf688d0000000000004a93400000000000c19240000000000030914040e2010007000000"
    "0000f0400000c0bf00000040000050400000003f0000f840000000410000803e0201118f8d")
# HEARTBEAT of a ground station (sysid 255, compid 190), seq 0
HEARTBEAT_FRAME = bytes.fromhex("fd09000000ffbe0000000000000006080004033d48")


def test_regeneration_reproduces_crc_extra(tmp_path):
    out = generate(out=tmp_path / "regen.py")
    spec = importlib.util.spec_from_file_location("regen", out)
    regen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(regen)
    committed = {i: c.crc_extra for i, c in mavlink.mavlink_map.items()}
    fresh = {i: c.crc_extra for i, c in regen.mavlink_map.items()}
    assert fresh == committed
    for msg_id, name in ((36200, "FORMATION_STATUS"), (36201, "FORMATION_NEIGHBOR"),
                         (36202, "FORMATION_ASSIGNMENT"), (36203, "FORMATION_ASSIGNMENT_ACK")):
        assert mavlink.mavlink_map[msg_id].msgname == name


def test_status_wire_bytes_are_stable():
    assert Codec(3, AGENT_COMPID).encode(STATUS.to_message()) == STATUS_FRAME
    (msg,) = Codec(255, 190).decode(STATUS_FRAME)
    assert FormationStatus.from_message(msg) == STATUS


def test_standard_messages_interoperate_with_pymavlink_stock_dialect():
    ours = Codec(255, 190)
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                           0, 0, mavlink.MAV_STATE_ACTIVE, 3)
    assert ours.encode(hb) == HEARTBEAT_FRAME
    peer = stock.MAVLink(None, srcSystem=1, srcComponent=1)
    (got,) = peer.parse_buffer(HEARTBEAT_FRAME)
    assert got.get_type() == "HEARTBEAT" and got.get_srcSystem() == 255
    frame = stock.MAVLink_global_position_int_message(1000, 371773000, -35986000, 720000,
                                                      50000, 100, -200, 5, 9000).pack(peer)
    (pos,) = Codec(255, 190).decode(bytes(frame))
    assert (pos.lat, pos.lon, pos.alt, pos.hdg) == (371773000, -35986000, 720000, 9000)


def test_unknown_message_ids_are_counted_not_returned():
    frame = bytearray(HEARTBEAT_FRAME)
    frame[7:10] = (4242).to_bytes(3, "little")  # an id no dialect defines
    rx = Codec(255, 190)
    assert rx.decode(bytes(frame)) == [] and rx.stats.unknown_ids == 1


def test_sequence_numbers_advance_and_wrap():
    c = Codec(1, 1)
    frames = [c.encode(STATUS.to_message()) for _ in range(258)]
    assert [f[4] for f in frames[:3]] == [0, 1, 2] and frames[256][4] == 0
    assert c.stats.frames_out == 258 and c.stats.bytes_out == sum(map(len, frames))


@pytest.mark.parametrize("path", [LineSpec(12.5, -40.25, 0.75),
                                  EllipseSpec(-3.5, 8.0, 120.0, 80.0, 0.3, -1)])
def test_assignment_round_trip(path):
    a = Assignment(4, 12, path, (2, 3, 9))
    (msg,) = Codec(4, AGENT_COMPID).decode(Codec(255, 190).encode(a.to_message()))
    back = Assignment.from_message(msg)
    assert back.neighbours == (2, 3, 9) and back.revision == 12 and back.target_system == 4
    assert type(back.path) is type(path)
    for f in path.__dataclass_fields__:
        assert getattr(back.path, f) == pytest.approx(getattr(path, f), rel=1e-7, abs=1e-6)


def _assignment_msg(**change):
    m = Assignment(4, 1, EllipseSpec(0, 0, 50, 40, 0, 1), (2,)).to_message()
    for k, v in change.items():
        setattr(m, k, v)
    return m


@pytest.mark.parametrize(("change", "words"), [
    ({"path_type": 9}, "path_type: unknown path type 9"),
    ({"param": [0, 0, 0.0, 40, 0, 1]}, "param[2]: semi-axis must be > 0"),
    ({"param": [0, 0, 50, 40, 0, 0.5]}, "param[5]: direction must be +1 or -1"),
    ({"param": [0, math.nan, 50, 40, 0, 1]}, "param[1]: not a finite number"),
    ({"neighbor_count": 40}, "neighbor_count: 40 exceeds 32"),
    ({"neighbors": [4] + [0] * 31}, "neighbours[0]: 4 is not another drone's sysid"),
])
def test_invalid_assignment_names_the_field(change, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        Assignment.from_message(_assignment_msg(**change))


def test_neighbour_and_ack_round_trip():
    n = NeighborState(3, 5, 2, 40000, 70000, 501.5, 7.9, 480.0, 8.0, 0.4, 3)
    (m,) = Codec(3, AGENT_COMPID).decode(Codec(255, 190).encode(n.to_message()))
    got = NeighborState.from_message(m)
    assert got.held_ms == 65535  # clamped to the field
    assert (got.x_bar_m, got.rear_m, got.neighbor_sysid, got.rear_via) == (501.5, 480.0, 5, 3)
    ack = AssignmentAck(255, 9, "old_revision")
    (m,) = Codec(255, 190).decode(Codec(3, AGENT_COMPID).encode(ack.to_message()))
    assert AssignmentAck.from_message(m) == ack


def test_a_value_s_transit_is_measured_in_the_target_s_clock_when_the_station_stamps_it():
    # held 120 ms by the station, which reckoned our clock at 41.000 s as it sent; it arrived
    # at 41.350 s of our clock: 350 ms on the way (its waits and the radio's), whatever the
    # station's round-trip estimate (transit_ms) said
    n = NeighborState(3, 5, 2, 40000, 120, 501.5, 7.9, transit_ms=40, sent_time_us=41_000_000)
    (m,) = Codec(3, AGENT_COMPID).decode(Codec(255, 190).encode(n.to_message()))
    got = NeighborState.from_message(m)
    assert got.sent_time_us == 41_000_000
    assert got.age_at_arrival_s(41.350) == pytest.approx(0.470)
    # our clock a little behind the station's reckoning of it: counts against the hold
    assert got.age_at_arrival_s(40.950) == pytest.approx(0.070)


@pytest.mark.parametrize("sent_time_us, why", [
    (0, "no stamp (no FORMATION_STATUS of ours heard yet)"),
    (1_765_000_000_000_000, "Unix time, as an older station sent"),
    (900_000_000, "the station's reckoning from before we rebooted"),
])
def test_without_a_stamp_in_our_clock_the_station_s_transit_estimate_is_used(sent_time_us,
                                                                             why):
    n = NeighborState(3, 5, 2, 40000, 120, 501.5, 7.9, transit_ms=40, sent_time_us=sent_time_us)
    assert n.age_at_arrival_s(41.350) == pytest.approx(0.160), why


NOW = 1_765_000_000.0  # a Unix time, passed in (codecs read no clock)


def _signed_pair(tx_key="field day", rx_key="field day"):
    tx, rx = Codec(3, AGENT_COMPID), Codec(255, 190)
    tx.enable_signing(signing_key(tx_key), NOW)
    rx.enable_signing(signing_key(rx_key), NOW,
                      allow_unsigned={mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
    return tx, rx


def test_signed_frames_are_accepted():
    tx, rx = _signed_pair()
    frame = tx.encode(STATUS.to_message())
    assert frame[2] & mavlink.MAVLINK_IFLAG_SIGNED and len(frame) == len(STATUS_FRAME) + 13
    assert len(rx.decode(frame)) == 1 and rx.stats.refused_signature == 0


def test_unsigned_frames_are_refused_unless_allowed():
    _, rx = _signed_pair()
    assert rx.decode(STATUS_FRAME) == [] and rx.stats.refused_signature == 1
    radio = Codec(3, 68).encode(mavlink.MAVLink_radio_status_message(200, 190, 10, 90, 80, 0, 0))
    assert [m.get_type() for m in rx.decode(radio)] == ["RADIO_STATUS"]


def test_wrong_key_is_refused():
    tx, rx = _signed_pair(tx_key="not the key")
    assert rx.decode(tx.encode(STATUS.to_message())) == []
    assert rx.stats.refused_signature == 1 and rx.stats.bad_frames == 0


def test_replayed_frame_is_refused():
    tx, rx = _signed_pair()
    frame = tx.encode(STATUS.to_message())
    assert len(rx.decode(frame)) == 1
    assert rx.decode(frame) == [] and rx.stats.refused_signature == 1
    assert len(rx.decode(tx.encode(STATUS.to_message()))) == 1  # a fresh one still passes


def test_signing_keys_and_timestamps():
    assert signing_key("a" * 64) == bytes.fromhex("a" * 64)
    assert len(signing_key("passphrase")) == 32 and signing_key("x") != signing_key("y")
    with pytest.raises(ValueError, match="empty"):
        signing_key("")
    assert signing_timestamp(1420070400 + 1.0) == 100000
    with pytest.raises(ValueError, match="32 bytes"):
        Codec(1, 1).enable_signing(b"short", NOW)


def test_fuzzed_datagrams_never_raise_and_valid_frames_still_decode():
    rng = random.Random(0)
    rx = Codec(255, 190)
    tx = Codec(3, AGENT_COMPID)
    good = [tx.encode(STATUS.to_message()), HEARTBEAT_FRAME,
            tx.encode(Assignment(3, 1, LineSpec(0, 0, 0), (2,)).to_message())]
    originals = {bytes(m.get_msgbuf()) for f in good for m in Codec(9, 9).decode(f)}
    decoded = 0
    for k in range(100_000):
        base = bytearray(rng.choice(good))
        kind = k % 4
        if kind == 0:  # bit flips
            for _ in range(rng.randint(1, 4)):
                base[rng.randrange(len(base))] ^= 1 << rng.randrange(8)
        elif kind == 1:  # truncation
            base = base[: rng.randrange(len(base))]
        elif kind == 2:  # random bytes, sometimes starting with the magic
            base = bytearray(rng.randbytes(rng.randint(0, 300)))
            if rng.random() < 0.5 and base:
                base[0] = 0xFD
        else:  # two frames glued, the first damaged
            base = base[: rng.randrange(1, len(base))] + bytearray(rng.choice(good))
        for m in rx.decode(bytes(base)):
            # nothing damaged is ever accepted: what decodes is one of the frames sent
            assert bytes(m.get_msgbuf()) in originals, (k, m)
            decoded += 1
        rx.mav.buf, rx.mav.buf_index = bytearray(), 0  # one datagram is one UDP packet
    assert rx.stats.bad_frames > 10_000 and rx.stats.unknown_ids > 0
    assert decoded > 0
    assert [m.get_type() for m in rx.decode(HEARTBEAT_FRAME)] == ["HEARTBEAT"]


def test_parser_resyncs_after_garbage_within_a_datagram():
    rx = Codec(255, 190)
    # noise without either magic byte: a stray 0xFD/0xFE starts a frame that swallows what
    # follows up to the length its header claims, which is MAVLink framing, not a bug
    noise = bytes(b for b in random.Random(1).randbytes(200) if b not in (0xFD, 0xFE))
    got = rx.decode(noise + HEARTBEAT_FRAME + STATUS_FRAME)
    assert [m.get_type() for m in got] == ["HEARTBEAT", "FORMATION_STATUS"]
    assert rx.stats.bad_frames >= 1


def test_the_meeting_plan_travels_as_an_extension_mm_exact_far_from_home():
    # positions relative to x_bar (double) in float32: 72 km out (an hour at 20 m/s) they stay
    # within a millimetre, where float32 absolute would be 8 mm; rates, tau and vias as sent
    x_bar = 72_000.123
    plan = (x_bar + 10.25, 6.1, 7.3, x_bar - 3.5, 8.4, 7.9, 8.1, 41.5, x_bar + 250.0, 0.2,
            x_bar + 340.75, -0.4)
    via = (2, 2, 2, 0, 0, 0, 4, 4, 2, 2, 0, 0)
    status = FormationStatus(5000, 1, x_bar + 2.0, x_bar, 7.5, 0.0, 0.0, 3.0, 1.0, 7.0,
                             law="meeting", plan=plan, plan_via=via)
    (m,) = Codec(255, 190).decode(Codec(3, AGENT_COMPID).encode(status.to_message()))
    got = FormationStatus.from_message(m)
    assert got.law == "meeting" and got.plan_via == via
    assert got.plan == pytest.approx(plan, abs=1e-3)
    relayed = NeighborState.relaying(got, 4, 3, 100)
    (m,) = Codec(4, AGENT_COMPID).decode(Codec(255, 190).encode(relayed.to_message()))
    heard = NeighborState.from_message(m)
    assert heard.plan == pytest.approx(plan, abs=1e-3) and heard.plan_via == via
    # the other laws send no plan: zeros, truncated, so their frames keep their length
    (m,) = Codec(255, 190).decode(STATUS_FRAME)
    assert FormationStatus.from_message(m).plan == ()  # and its bytes: test_status_wire_bytes
    with pytest.raises(ValueError, match="plan: 12 estimates and 12 vias"):
        FormationStatus(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, plan=plan[:10], plan_via=via).to_message()
