"""Gains as MAVLink parameters: the table, validation like a config, retuning in flight, and a
stock pymavlink parameter client (what QGroundControl or MAVProxy would do) over UDP."""

import asyncio
import os
import socket
import threading

import numpy as np
import pytest

from formation.config import load_config
from sim.swarm import Swarm, build_drones
from wire import params

os.environ.setdefault("MAVLINK20", "1")  # before mavutil: MAVLink 2 on the client side
from pymavlink import mavutil

from tests import CONFIGS

REAL32 = mavutil.mavlink.MAV_PARAM_TYPE_REAL32


def test_names_fit_mavlink_and_values_round_trip():
    g = load_config(CONFIGS / "default_8.yaml").gains.gains()
    table = dict(params.values(g, 1.5))
    assert all(len(n) <= 16 for n in table) and len(table) == len(params.NAMES)
    assert table["FORM_V"] == 8.0 and table["FORM_LAW"] == 1.0 and table["FORM_AMPLAW"] == 1.0
    assert params.apply(g, "FORM_LAW", 0.0).consensus_law == "paper"
    assert params.apply(g, "FORM_AMAX", 0.0).a_max is None  # 0 = automatic
    assert params.apply(g, "FORM_SLOPE", 0.1).slope == 0.1


@pytest.mark.parametrize(("name", "value", "words"), [
    ("FORM_AMAX", 50.0, "exceeds v/w"),  # 8 / 0.6 = 13.3 m
    ("FORM_LAW", 3.0, "not one of 0 (paper), 1 (rearmost), 2 (meeting)"),
    ("FORM_KA", 0.5, "greater than 1"),
    ("FORM_V", float("nan"), "not a finite number"),
    ("FORM_BOGUS", 1.0, "no such parameter"),
])
def test_refused_values_say_why(name, value, words):
    g = load_config(CONFIGS / "default_8.yaml").gains.gains()
    with pytest.raises(ValueError, match=name) as err:
        params.apply(g, name, value)
    assert words in str(err.value)


def test_a_retune_in_flight_keeps_amplitude_window_and_law_state():
    cfg = load_config(CONFIGS / "default_8.yaml")
    (drone,) = build_drones(cfg, 0, {3})
    for k in range(1500):  # 15 s
        drone.step(k * 0.01, 0.01)
    g0 = drone.agent.guidance
    a0, avg0 = g0.amplitude.copy(), g0.average
    assert drone.agent.set_param("FORM_SLOPE", 0.1) is None
    g1 = drone.agent.guidance
    assert g1 is not g0 and g1.gains.slope == 0.1
    assert np.array_equal(g1.amplitude, a0) and g1.average.full
    assert g1.average is not avg0 and g1.average.x_bar == pytest.approx(avg0.x_bar)
    assert drone.agent.set_param("FORM_WINDOW", 1.0) is None  # other window: refills
    assert not drone.agent.guidance.average.full
    assert drone.agent.set_param("FORM_KA", 0.5) is not None  # refused: nothing changed
    assert drone.agent.gains.k_a == 1.35


def test_a_stock_parameter_client_lists_and_sets_gains_over_udp():
    cfg = load_config(CONFIGS / "delta_3.yaml")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                        source_component=190)
    swarm = Swarm(build_drones(cfg, 0, {2}), cfg.sim.dt_s)
    flying = threading.Thread(target=lambda: asyncio.run(
        swarm.run(("127.0.0.1", port), 16.0, speedup=4.0)))
    flying.start()
    try:
        assert client.wait_heartbeat(timeout=5) is not None
        client.mav.param_request_list_send(2, 191)
        got = {}
        while len(got) < len(params.NAMES):
            m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
            assert m is not None, f"only {sorted(got)}"
            got[m.param_id] = (m.param_value, m.param_index, m.param_count)
        assert {c for _, _, c in got.values()} == {len(params.NAMES)}
        assert sorted(i for _, i, _ in got.values()) == list(range(len(params.NAMES)))
        client.mav.param_set_send(2, 191, b"FORM_SLOPE", 0.09, REAL32)
        m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
        assert m.param_id == "FORM_SLOPE" and m.param_value == pytest.approx(0.09)
        client.mav.param_set_send(2, 191, b"FORM_AMAX", 99.0, REAL32)
        m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
        assert m.param_id == "FORM_AMAX" and m.param_value == got["FORM_AMAX"][0]  # unchanged
        texts = []
        while (t := client.recv_match(type="STATUSTEXT", blocking=True, timeout=2)) is not None:
            texts.append(t.text)
            if t.text.endswith("m)") or "\x00" in t.text or len(t.text) < 50:
                break
        assert "refused FORM_AMAX" in "".join(texts)
    finally:
        flying.join(timeout=30)
        client.close()
    assert swarm.drones[0].agent.gains.slope == pytest.approx(0.09)
