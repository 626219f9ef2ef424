"""The simulated autopilot (component 1) answers what a ground station asks an autopilot at
once: its own read-only parameters, AUTOPILOT_VERSION without FTP, and a NAK for FTP."""

from tests.sim.test_vehicle import _wire, drone  # noqa: F401 (the fixture)
from wire import formation_dialect as mavlink
from wire.codec import Codec
from wire.messages import AGENT_COMPID


def _all(replies):
    """Every reply through real bytes, as the ground station reads it: (compid, message)."""
    out = []
    for comp, m in replies:
        (got,) = Codec(255, 190).decode(Codec(2, comp).encode(m))
        out.append((got.get_srcComponent(), got))
    return out


def test_each_component_lists_its_own_parameters(drone):  # noqa: F811
    _, d = drone
    ask = mavlink.MAVLink_param_request_list_message(2, 1)
    ap = _all(d.handle(_wire(ask, 255, 190), 3.0))
    assert {c for c, _ in ap} == {1}
    names = {m.param_id: m.param_value for _, m in ap}
    assert names["SYSID_THISMAV"] == 2 and names["AIRSPEED_CRUISE"] == d.plant.airspeed[0]
    assert all(m.param_count == len(ap) for _, m in ap)
    every = _all(d.handle(_wire(mavlink.MAVLink_param_request_list_message(2, 0), 255, 190),
                          3.0))
    by_comp = {c: [m.param_id for cc, m in every if cc == c] for c in (1, AGENT_COMPID)}
    assert set(by_comp[1]) == set(names) and "FORM_SLOPE" in by_comp[AGENT_COMPID]
    for c, ids in by_comp.items():  # each with its own count and indices
        ms = [m for cc, m in every if cc == c]
        assert sorted(m.param_index for m in ms) == list(range(len(ids)))
        assert all(m.param_count == len(ids) for m in ms)


def test_a_set_on_the_autopilot_is_refused_with_the_value_in_force(drone):  # noqa: F811
    _, d = drone
    s = mavlink.MAVLink_param_set_message(2, 1, b"AIRSPEED_CRUISE", 30.0,
                                          mavlink.MAV_PARAM_TYPE_REAL32)
    replies = _all(d.handle(_wire(s, 255, 190), 3.0))
    value = next(m for _, m in replies if m.get_type() == "PARAM_VALUE")
    text = next(m for _, m in replies if m.get_type() == "STATUSTEXT")
    assert value.param_value == d.plant.airspeed[0] != 30.0
    assert "read-only" in text.text and d.plant.airspeed[0] != 30.0
    read = mavlink.MAVLink_param_request_read_message(2, 1, b"SYSID_THISMAV", -1)
    ((comp, m),) = _all(d.handle(_wire(read, 255, 190), 3.0))
    assert comp == 1 and m.param_value == 2.0


def test_autopilot_version_has_no_ftp_and_ftp_is_refused_at_once(drone):  # noqa: F811
    _, d = drone
    ask = mavlink.MAVLink_command_long_message(2, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                               mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                               0, 0, 0, 0, 0, 0)
    replies = _all(d.handle(_wire(ask, 255, 190), 3.0))
    ack = next(m for _, m in replies if m.get_type() == "COMMAND_ACK")
    version = next(m for _, m in replies if m.get_type() == "AUTOPILOT_VERSION")
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert not version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_FTP
    # MAVProxy's and QGC's parameter download opens @PARAM/param.pck over FTP first
    req = bytearray(251)
    req[0:2], req[2], req[3], req[4] = (41).to_bytes(2, "little"), 0, 4, 16
    req[12:28] = b"@PARAM/param.pck"
    ftp = mavlink.MAVLink_file_transfer_protocol_message(0, 2, 1, list(req))
    ((comp, nak),) = _all(d.handle(_wire(ftp, 255, 190), 3.0))
    p = bytes(nak.payload)
    assert comp == 1 and (nak.target_system, nak.target_component) == (255, 190)
    assert int.from_bytes(p[0:2], "little") == 42 and p[3] == 129 and p[5] == 4
    assert p[4] == 1 and p[12] == 10  # NAK of OpenFileRO: FileNotFound
