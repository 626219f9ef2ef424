"""Ground stations are peers, not drones: a HEARTBEAT of type GCS (QGroundControl, MAVProxy)
over a real socket is listed as a ground station, never "not in the config", never lost,
never sent TIMESYNC or relayed values."""

import asyncio
import time

from formation.config import load_config
from gcs.core.alerts import alerts
from gcs.core.station import Station
from tests import CONFIGS
from tests.gcs.core.test_station_links import udp, with_station
from wire import formation_dialect as mavlink
from wire.codec import Codec

CFG = load_config(CONFIGS / "delta_3.yaml")


def _gcs_heartbeat():
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                             0, 0, mavlink.MAV_STATE_ACTIVE, 3)


def test_a_ground_station_on_a_link_is_listed_as_one_and_never_treated_as_a_drone():
    station = Station(CFG, ["udpin:127.0.0.1:0"], lost_after_s=1.0)
    gcs, sock = Codec(254, 190), udp()
    heard, sent = [], []

    async def body():
        addr = station.links[0].bound
        # a parameter request first, as MAVProxy may send before its first heartbeat
        sock.sendto(gcs.encode(mavlink.MAVLink_param_request_list_message(1, 191)), addr)
        end = time.monotonic() + 3.5
        while time.monotonic() < end:
            sock.sendto(gcs.encode(_gcs_heartbeat()), addr)
            sent.append(1)
            await asyncio.sleep(0.5)
            while True:
                try:
                    heard.extend(m.get_type() for m in Codec(255, 190).decode(sock.recv(500)))
                except BlockingIOError:
                    break
        await asyncio.sleep(1.5)  # silent past the lost timeout: a drone would be lost now

    asyncio.run(with_station(station, body))
    sock.close()
    assert 254 not in station.vehicles
    (g,) = station.snapshot()["ground_stations"]
    assert (g["sysid"], g["compid"], g["frames"]) == (254, 190, len(sent))  # its heartbeats
    kinds = [k for k, _, _ in station.fleet.events]
    assert "ground_station" in kinds and "unknown_drone" not in kinds and "lost" not in kinds
    assert not [a for a in alerts(station) if a.get("sysid") == 254]
    assert "TIMESYNC" not in heard and "FORMATION_NEIGHBOR" not in heard
    assert "HEARTBEAT" in heard  # the station's own, as to any peer on its link
