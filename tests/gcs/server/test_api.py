"""The REST API with FastAPI's TestClient, the station core running in its lifespan, and
simulated drones (a real swarm on loopback UDP, in a thread) where drones must answer."""

import asyncio
import json
import re
import socket
import tempfile
import threading
import time
from pathlib import Path

import pytest
import yaml
from fastapi.testclient import TestClient

from formation.config import load_config
from gcs.server.app import create_app
from gcs.server.settings import Settings
from sim.swarm import Swarm, build_drones
from tests import CONFIGS
from wire import formation_dialect as mavlink
from wire.codec import Codec
from wire.messages import Flags

DELTA = CONFIGS / "delta_3.yaml"
TOKEN, READ = "write-token-for-tests", "read-token-for-tests"
W = {"Authorization": f"Bearer {TOKEN}"}
R = {"Authorization": f"Bearer {READ}"}


def app_for(config=DELTA):
    return create_app(Settings(config_path=config, links=["udpin:127.0.0.1:0"], token=TOKEN,
                               read_token=READ, record_dir=None))


class Flying:
    """A swarm of the config's drones (or ``only``) against the app's station, in a thread."""

    def __init__(self, client, only=None, seconds=60.0, speedup=4.0, config=DELTA):
        cfg = load_config(config)
        self.swarm = Swarm(build_drones(cfg, 0, only), cfg.sim.dt_s)
        self.stop = None
        addr = client.app.state.bound

        async def main():
            self.stop = asyncio.Event()
            await self.swarm.run(addr, seconds, speedup, self.stop)

        self.thread = threading.Thread(target=lambda: asyncio.run(main()))
        self.thread.start()

    def close(self):
        while self.stop is None:
            time.sleep(0.01)
        self.stop.set()
        self.thread.join(timeout=20)


def wait_for(cond, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, "condition not met in time"
        time.sleep(0.05)


@pytest.fixture
def client():
    with TestClient(app_for()) as c:
        yield c


def test_every_route_but_health_needs_a_token(client):
    assert client.get("/api/health").json()["ok"] is True
    assert client.get("/api/vehicles").status_code == 401
    assert client.get("/api/vehicles", headers={"Authorization": "Bearer nope"}).status_code == 401
    assert client.get("/api/vehicles", headers=R).status_code == 200
    assert client.get(f"/api/vehicles?token={READ}").status_code == 200  # browsers
    r = client.post("/api/commands/engage", json={"engage": True}, headers=R)
    assert r.status_code == 403 and "only read" in r.json()["detail"]
    assert client.post("/api/links", json={"url": "udpin:127.0.0.1:0"}).status_code == 401
    with pytest.raises(Exception), client.websocket_connect("/ws") as ws:  # noqa: B017
        ws.receive_text()


def test_the_dashboard_reads_its_flag_bits_from_the_dialect(client):
    r = client.get("/flags.js")  # a static asset: no token, says nothing about the fleet
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/javascript")
    line = next(ln for ln in r.text.splitlines() if ln.startswith("const FLAGS"))
    flags = json.loads(line[line.index("(") + 1:line.rindex(")")])
    assert flags == {k: v for k, v in vars(Flags).items() if k.isupper()}
    assert flags["ENGAGED"] == mavlink.FORMATION_STATUS_FLAGS_ENGAGED
    app_js = (CONFIGS.parent / "web" / "app.js").read_text()
    assert "FLAGS.ENGAGED" in app_js and not re.search(r"flags\s*&\s*\d", app_js)
    # and one colour per drone: the plots take the palette the 3D scene draws with
    from gcs.server.palette import DRONE_COLOURS

    line = next(ln for ln in r.text.splitlines() if ln.startswith("const DRONE_COLOURS"))
    assert json.loads(line[line.index("(") + 1:line.rindex(")")]) == list(DRONE_COLOURS)
    assert "COLOURS = DRONE_COLOURS" in (CONFIGS.parent / "web" / "plots.js").read_text()


def test_a_broken_config_is_refused_with_field_paths_and_changes_nothing(client):
    bad = yaml.safe_load(DELTA.read_text())
    bad["graph"]["edges"].append([2, 7])
    bad["gains"]["consensus"]["slope_mps_per_m"] = -1
    before = client.get("/api/formation", headers=R).json()
    r = client.post("/api/formation/apply", files={"file": ("bad.yaml", yaml.safe_dump(bad))},
                    headers=W)
    assert r.status_code == 422
    locs = {p["loc"]: p["msg"] for p in r.json()["detail"]["problems"]}
    assert "gains.consensus.slope_mps_per_m" in locs
    r = client.post("/api/formation/validate", content="drones: [{id: 1", headers=W)
    assert r.status_code == 422 and "not valid YAML" in r.json()["detail"]["message"]
    assert client.get("/api/formation", headers=R).json() == before


def test_a_curve_law_is_refused_for_a_formation_with_a_stock_autopilot(client):
    # the meeting law plans on each drone's speed curve, which a stock autopilot's agent has
    # not got (only the simulator measures one): refused before anything is sent; simulated
    # drones may fly it, so delta_3 with it validates
    cfg = yaml.safe_load((CONFIGS / "arduplane_3.yaml").read_text())
    cfg["gains"]["consensus"]["law"] = "meeting"
    before = client.get("/api/formation", headers=R).json()
    r = client.post("/api/formation/apply",
                    files={"file": ("meeting.yaml", yaml.safe_dump(cfg))}, headers=W)
    assert r.status_code == 422
    locs = {p["loc"]: p["msg"] for p in r.json()["detail"]["problems"]}
    assert "speed curve" in locs["gains.consensus.law"]
    assert "drones[0] flies a stock autopilot" in locs["gains.consensus.law"]
    assert client.get("/api/formation", headers=R).json() == before
    delta = yaml.safe_load(DELTA.read_text())
    delta["gains"]["consensus"]["law"] = "meeting"
    r = client.post("/api/formation/validate", content=yaml.safe_dump(delta),
                    headers={**W, "content-type": "application/yaml"})
    assert r.status_code == 200, r.text


@pytest.mark.parametrize(("where", "literal", "loc"), [
    (("gains", "v_mps"), ".inf", "gains.v_mps"),
    (("gains", "v_mps"), "1e308", "gains.v_mps"),
    (("drones", 0, "path", "heading_rad"), ".nan", "drones[0].path.heading_rad"),
    (("drones", 0, "path", "origin_m"), "[1e308, 0]", "drones[0].path.origin_m[0]"),
    (("drones", 0, "airspeed_offset_mps"), ".nan", "drones[0].airspeed_offset_mps"),
    (("gains", "consensus", "slope_mps_per_m"), ".inf", "gains.consensus.slope_mps_per_m"),
])
def test_non_finite_or_unphysical_numbers_are_refused_before_anything_is_pushed(
        client, where, literal, loc):
    """YAML's .inf / .nan and 1e308: validate said valid, apply pushed, then failed half-way."""
    cfg = yaml.safe_load(DELTA.read_text())
    node = cfg
    for key in where[:-1]:
        node = node[key] if isinstance(key, int) else node.setdefault(key, {})
    node[where[-1]] = "@"
    text = yaml.safe_dump(cfg).replace("'@'", literal)
    before = client.get("/api/formation", headers=R).json()
    for route in ("validate", "apply"):
        r = client.post(f"/api/formation/{route}", content=text,
                        headers={**W, "Content-Type": "application/yaml"})
        assert r.status_code == 422, (route, r.status_code, r.text[:200])
        assert loc in {p["loc"] for p in r.json()["detail"]["problems"]}, r.json()
    assert client.get("/api/formation", headers=R).json() == before


def test_oversized_deep_or_huge_documents_are_refused_by_what_is_wrong(client):
    before = client.get("/api/formation", headers=R).json()
    yaml_h = {**W, "Content-Type": "application/yaml"}
    json_h = {**W, "Content-Type": "application/json"}
    # 1 MB: refused from its Content-Length (it was read whole, parsed for 6 s, then 413)
    r = client.post("/api/formation/validate", content=b"- 1\n" * 262_144, headers=yaml_h)
    assert r.status_code == 413 and "1048576 bytes" in r.json()["detail"]
    r = client.post("/api/formation/apply", files={"file": ("big.yaml", b"#" * 400_000)},
                    headers=W)
    assert r.status_code == 413
    # within the size limit, but more values than any config has
    r = client.post("/api/formation/validate", content=b"- 1\n" * 60_000, headers=yaml_h)
    assert r.status_code == 422 and "more than 20000 values" in r.json()["detail"]["message"]
    # an alias bomb: small, exponential once expanded
    bomb = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{chr(98 + k)}: &{chr(98 + k)} [*{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}, "
        f"*{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}]\n"
        for k in range(8))
    r = client.post("/api/formation/validate", content=bomb, headers=yaml_h)
    assert r.status_code == 422 and "more than 20000 values" in r.json()["detail"]["message"]
    # nested 1 000 deep, as JSON and as YAML (500 before)
    for text, h in (("[" * 1000 + "]" * 1000, json_h), ("[" * 1000 + "]" * 1000, yaml_h),
                    ('{"a":' * 5000 + "1" + "}" * 5000, json_h)):
        r = client.post("/api/formation/validate", content=text, headers=h)
        assert r.status_code == 422, (text[:10], r.status_code)
        assert "nested deeper than 32" in r.json()["detail"]["message"]
    assert client.get("/api/formation", headers=R).json() == before


def test_a_name_that_is_not_text_is_refused_and_the_formation_stays_readable(client):
    cfg = yaml.safe_load(DELTA.read_text())
    cfg["name"] = "@"
    body = json.dumps(cfg).replace('"@"', '"bad \\ud800 name"')
    for route in ("validate", "apply"):
        r = client.post(f"/api/formation/{route}", content=body,
                        headers={**W, "Content-Type": "application/json"})
        assert r.status_code == 422, (route, r.status_code)
        (problem,) = r.json()["detail"]["problems"]
        assert problem["loc"] == "name" and "lone surrogate" in problem["msg"]
    assert client.get("/api/formation", headers=R).status_code == 200


def test_validate_shows_the_diff(client):
    new = yaml.safe_load(DELTA.read_text())
    new["drones"][1]["path"]["origin_m"] = [0.0, 40.0]
    new["gains"]["consensus"]["slope_mps_per_m"] = 0.09
    r = client.post("/api/formation/validate", json=new, headers=R)
    d = r.json()["diff"]
    assert r.status_code == 200 and list(d["paths"]) == ["2"]
    assert d["gains"] == {"FORM_SLOPE": {"old": pytest.approx(
        load_config(DELTA).gains.consensus.slope_mps_per_m), "new": 0.09}}
    assert not d["edges_added"] and not d["empty"]


def test_apply_needs_the_drones_unless_forced(client):
    new = yaml.safe_load(DELTA.read_text())
    new["drones"][0]["path"]["origin_m"] = [0.0, -5.0]
    r = client.post("/api/formation/apply", json=new, headers=W)
    assert r.status_code == 409 and "[1, 2, 3] are not connected" in r.json()["detail"]
    r = client.post("/api/formation/apply?force=true", json=new, headers=W)
    assert r.status_code == 200 and r.json()["outcome"] == "applied"
    assert {k: v["state"] for k, v in r.json()["drones"].items()} == dict.fromkeys("123",
                                                                                    "pending")
    assert client.get("/api/formation", headers=R).json()["pending"] == [1, 2, 3]


def test_apply_reaches_every_drone_and_they_report_the_new_revision(client):
    fly = Flying(client)
    try:
        wait_for(lambda: len(client.get("/api/vehicles", headers=R).json()) == 3)
        new = yaml.safe_load(DELTA.read_text())
        new["drones"][2]["path"]["origin_m"] = [0.0, 70.0]
        new["gains"]["consensus"]["slope_mps_per_m"] = 0.09
        r = client.post("/api/formation/apply", json=new, headers=W)
        body = r.json()
        assert r.status_code == 200 and body["outcome"] == "applied", body
        assert body["revision"] == 1
        assert all(v["state"] == "acked" for v in body["drones"].values())

        def revisions():
            return {v["sysid"]: (v["status"] or {}).get("revision")
                    for v in client.get("/api/vehicles", headers=R).json()}
        wait_for(lambda: revisions() == {1: 1, 2: 1, 3: 1})
        agents = {d.sysid: d.agent for d in fly.swarm.drones}
        assert agents[3].path.origin_y_m == 70.0 and agents[1].gains.slope == pytest.approx(0.09)
        events = client.get("/api/events", headers=R).json()["events"]
        assert any("operator@" in e["text"] and "revision 1 applied" in e["text"]
                   for e in events)
    finally:
        fly.close()


def test_a_drone_that_never_answers_rolls_the_apply_back(client):
    fly = Flying(client, only={1, 2})
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # "drone 3": talks, never acks
    silent.bind(("127.0.0.1", 0))
    codec = Codec(3, 1)
    stop = threading.Event()

    def beat():
        while not stop.is_set():
            silent.sendto(codec.encode(mavlink.MAVLink_heartbeat_message(1, 0, 0, 0, 4, 3)),
                          client.app.state.bound)
            time.sleep(0.2)

    beating = threading.Thread(target=beat)
    beating.start()
    try:
        wait_for(lambda: len(client.get("/api/vehicles", headers=R).json()) == 3)
        new = yaml.safe_load(DELTA.read_text())
        new["drones"][0]["path"]["origin_m"] = [0.0, -20.0]
        r = client.post("/api/formation/apply", json=new, headers=W)
        body = r.json()
        assert body["outcome"] == "rolled_back" and body["revision"] == 2
        assert body["drones"]["3"]["state"] == "timed_out"
        assert body["drones"]["1"] == {"state": "acked", "reason": "", "rollback": "acked"}
        agents = {d.sysid: d.agent for d in fly.swarm.drones}
        old = load_config(DELTA).drones[0].path.spec()
        assert agents[1].revision == 2 and agents[1].path == old  # the old path, newer number
        assert client.get("/api/formation", headers=R).json()["revision"] == 2
    finally:
        stop.set()
        beating.join()
        silent.close()
        fly.close()


def test_an_apply_that_raises_half_way_puts_every_drone_back(client):
    """Whatever raises (here the station's own switch to the new config, after every drone
    acked it): the drones already on the new revision get the old config again."""
    fly = Flying(client)
    station = client.app.state.station
    try:
        wait_for(lambda: len(client.get("/api/vehicles", headers=R).json()) == 3)
        new = yaml.safe_load(DELTA.read_text())
        new["drones"][0]["path"]["origin_m"] = [0.0, -20.0]
        switch = station.reconfigure

        def broken(cfg):
            if cfg.drones[0].path.origin_m == (0.0, -20.0):
                raise RuntimeError("disk full")
            switch(cfg)
        station.reconfigure = broken
        r = client.post("/api/formation/apply", json=new, headers=W)
        station.reconfigure = switch
        body = r.json()
        assert r.status_code == 200 and body["outcome"] == "rolled_back", body
        assert "RuntimeError: disk full" in body["drones"]["1"]["reason"]
        assert all(d["rollback"] == "acked" for d in body["drones"].values())
        old = load_config(DELTA).drones[0].path
        agents = {d.sysid: d.agent for d in fly.swarm.drones}
        assert agents[1].revision == body["revision"] == 2 and agents[1].path == old.spec()
        assert station.cfg.drones[0].path == old
    finally:
        fly.close()


def test_edges_and_gains_edits_go_through_the_same_validation(client):
    r = client.put("/api/formation/edges", json={"edges": [[1, 2]]}, headers=W)
    assert r.status_code == 422
    assert "disconnected" in r.json()["detail"]["problems"][0]["msg"]
    r = client.put("/api/formation/edges", json={"edges": [[1, 3], [2, 3]]}, headers=W)
    assert r.status_code == 200 and r.json()["diff"]["edges_removed"] == [[1, 2]]
    g = load_config(DELTA).gains.model_dump()
    g["amplitude"]["a_max_m"] = 1000.0
    r = client.put("/api/formation/gains", json={"gains": g}, headers=W)
    assert r.status_code == 422 and "exceeds v/w" in r.json()["detail"]["problems"][0]["msg"]


def test_links_can_be_added_faulted_and_removed(client):
    r = client.post("/api/links", json={"url": "udpin:127.0.0.1:0?loss=0.1"}, headers=W)
    assert r.status_code == 201
    name = r.json()["name"]
    names = [x["name"] for x in client.get("/api/links", headers=R).json()]
    assert name in names and len(names) == 2
    for body, field in (({"loss": 2.0}, "loss"), ('{"delay_ms": NaN}', "delay_ms"),
                        ('{"jitter_ms": Infinity}', "jitter_ms"), ({"delay_ms": 1e308}, "delay_ms"),
                        ({"seed": 10**30}, "seed")):
        kw = {"json": body} if isinstance(body, dict) else {
            "content": body, "headers": {**W, "Content-Type": "application/json"}}
        r = client.put(f"/api/links/{name}/faults", **{"headers": W, **kw})
        assert r.status_code == 422, (body, r.status_code)
        assert [e["loc"][-1] for e in r.json()["detail"]] == [field], r.json()
    r = client.put(f"/api/links/{name}/faults", json={"delay_ms": 100}, headers=W)
    assert r.status_code == 200
    assert client.post("/api/links", json={"url": "tcp:nowhere"}, headers=W).status_code == 422
    assert client.delete(f"/api/links/{name}", headers=W).status_code == 200
    last = client.get("/api/links", headers=R).json()[0]["name"]
    assert client.delete(f"/api/links/{last}", headers=W).status_code == 409
    assert client.get("/api/vehicles/9", headers=R).status_code == 404


def test_engage_reports_each_drone(client):
    fly = Flying(client)
    try:
        wait_for(lambda: len(client.get("/api/vehicles", headers=R).json()) == 3)
        r = client.post("/api/commands/engage", json={"engage": False, "sysids": [2, 9]},
                        headers=W)
        assert r.json()["results"] == {"2": {"state": "acked", "reason": ""},
                                       "9": {"state": "not_connected", "reason": ""}}
        assert not {d.sysid: d for d in fly.swarm.drones}[2].agent.engaged
    finally:
        fly.close()


def test_the_websocket_streams_the_fleet_state(client):
    fly = Flying(client)
    try:
        wait_for(lambda: len(client.get("/api/vehicles", headers=R).json()) == 3)
        with client.websocket_connect(f"/ws?token={READ}") as ws:
            states = [ws.receive_json() for _ in range(5)]
        assert {v["sysid"] for v in states[-1]["vehicles"]} == {1, 2, 3}
        assert states[-1]["t_unix_s"] > states[0]["t_unix_s"]
    finally:
        fly.close()


def test_a_simulated_swarm_starts_and_stops_from_the_api(client):
    r = client.post("/api/swarm", json={"speedup": 4}, headers=W)
    assert r.status_code == 201 and r.json()["running"]
    assert client.post("/api/swarm", json={}, headers=W).status_code == 409  # one at a time
    wait_for(lambda: len(client.get("/api/vehicles", headers=R).json()) == 3, 20.0)
    r = client.delete("/api/swarm", headers=W)
    assert r.status_code == 200 and not r.json()["running"]
    assert client.delete("/api/swarm", headers=W).status_code == 409
    assert client.post("/api/swarm", json={"speedup": 0}, headers=W).status_code == 422


def test_recorded_sessions_are_listed_reported_and_exported(tmp_path):
    app = create_app(Settings(config_path=DELTA, links=["udpin:127.0.0.1:0"], token=TOKEN,
                              read_token=READ, record_dir=tmp_path, viser=False))
    with TestClient(app) as c:
        fly = Flying(c, seconds=30.0)
        try:
            def rows():
                return c.get("/api/sessions", headers=R).json()[-1]["status_rows"]
            wait_for(lambda: rows() > 30, 20.0)
        finally:
            fly.close()
        (s,) = c.get("/api/sessions", headers=R).json()
        assert s["current"] and s["ended_unix_s"] is None and s["config"] == "delta_3"
        page = c.get(f"/api/sessions/{s['id']}/report?token={READ}")
        assert page.status_code == 200 and page.text.count("data:image/png;base64,") == 5
        exports = set(Path(tempfile.gettempdir()).glob("fgcs-export-*"))
        for _ in range(3):
            csv = c.get(f"/api/sessions/{s['id']}/export", headers=R)
            assert csv.status_code == 200 and csv.text.startswith("t_unix_s,sysid,")
        assert set(Path(tempfile.gettempdir()).glob("fgcs-export-*")) == exports  # none left
        for url in ("/api/sessions/99/report", "/api/sessions/-1/export",
                    f"/api/sessions/{10**30}/report", f"/api/sessions/{10**30}/export"):
            r = c.get(url, headers=R)
            assert r.status_code == 404, (url, r.status_code)
            detail = r.json()["detail"]
            assert detail.startswith("no session") and f"sessions: [{s['id']}]" in detail
            assert str(tmp_path) not in detail and "sqlite" not in detail  # no server paths
        r = c.post("/api/replay", json={"session_id": 10**30}, headers=W)
        assert r.status_code == 404 and str(tmp_path) not in r.json()["detail"]
        assert c.get("/api/sessions/1/export?format=xls", headers=R).status_code == 422


def test_events_keep_counting_past_the_thousand_kept(client):
    fleet = client.app.state.station.fleet
    for k in range(1005):
        fleet.event("test", 0, f"event {k}")
    total = fleet.events_total
    r = client.get(f"/api/events?since={total - 3}", headers=R).json()
    assert r["next"] == total and [e["text"] for e in r["events"]] == [
        "event 1002", "event 1003", "event 1004"]
    assert r["first_kept"] == total - 1000
    fleet.event("test", 0, "one more")  # new events are served after the thousandth
    r = client.get(f"/api/events?since={r['next']}", headers=R).json()
    assert [e["text"] for e in r["events"]] == ["one more"] and r["next"] == total + 1


def test_the_api_describes_its_state_and_its_config_bodies(client):
    spec = client.get("/openapi.json").json()
    schemas = spec["components"]["schemas"]
    ok = spec["paths"]["/api/vehicles"]["get"]["responses"]["200"]["content"]
    assert ok["application/json"]["schema"]["items"]["$ref"].endswith("/VehicleState")
    assert {"VehicleState", "StatusState", "Telemetry", "FormationConfig", "GainsConfig"} \
        <= set(schemas)
    body = spec["paths"]["/api/formation/apply"]["post"]["requestBody"]["content"]
    assert body["multipart/form-data"]["schema"]["properties"]["file"]["format"] == "binary"
    assert body["application/json"]["schema"]["$ref"] == "#/components/schemas/FormationConfig"
    refs = re.findall(r'"\$ref": "#/components/schemas/(\w+)"', json.dumps(spec))
    assert set(refs) <= set(schemas)  # every reference resolves
