"""The viser scene behind the station's auth: page and WebSocket proxied, share refused."""

import time

import msgspec
import pytest
import viser
import zstandard
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from gcs.server.app import create_app
from gcs.server.settings import Settings
from tests.gcs.server.test_api import DELTA, READ, TOKEN, Flying, R, wait_for

PROTOCOL = f"viser-v{viser.__version__}"


def window(frame: bytes) -> list[dict]:
    """viser's server-to-client frame: 8-byte sizes, zstd(msgpack), raw buffers after."""
    size = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + size],
                                                    max_output_size=1 << 26)
    return list(msgspec.msgpack.decode(inner)["messages"])


@pytest.fixture
def client():
    app = create_app(Settings(config_path=DELTA, links=["udpin:127.0.0.1:0"], token=TOKEN,
                              read_token=READ, record_dir=None, scene_hz=20.0))
    with TestClient(app) as c:
        yield c


def test_the_page_needs_a_token_and_learns_where_its_socket_is(client):
    assert client.get("/viser/").status_code == 401
    r = client.get(f"/viser/?token={READ}", follow_redirects=False)
    assert r.status_code == 307
    assert "websocket=ws%3A%2F%2Ftestserver%2Fviser%2Fws%3Ftoken%3D" in r.headers["location"]
    page = client.get(r.headers["location"])
    assert page.status_code == 200 and "<html" in page.text.lower()
    with pytest.raises(WebSocketDisconnect) as err, client.websocket_connect(
            "/viser/ws", subprotocols=[PROTOCOL]) as ws:
        ws.receive_bytes()
    assert err.value.code == 4401


def test_the_proxied_scene_carries_the_drones_and_refuses_share_requests(client):
    fly = Flying(client)
    try:
        wait_for(lambda: client.get("/api/scene", headers=R).json()["drones"] == 3)
        with client.websocket_connect(f"/viser/ws?token={READ}",
                                      subprotocols=[PROTOCOL]) as ws:
            assert ws.accepted_subprotocol == PROTOCOL
            kinds = set()
            end = time.monotonic() + 10
            while "BatchedMeshesMessage" not in kinds and time.monotonic() < end:
                kinds |= {m.get("type") for m in window(ws.receive_bytes())}
            ws.send_bytes(msgspec.msgpack.encode({"type": "ShareUrlRequest"}))
            wait_for(lambda: client.get("/api/scene", headers=R).json()["proxied"][
                "refused_share"] == 1)
            assert client.get("/api/scene", headers=R).json()["proxied"]["clients"] == 1
        assert "BatchedMeshesMessage" in kinds, sorted(k for k in kinds if k)
    finally:
        fly.close()


def test_releasing_a_path_gizmo_proposes_a_revision_the_operator_applies(client):
    import math
    from types import SimpleNamespace

    fly = Flying(client)
    scene = client.app.state.scene
    try:
        wait_for(lambda: len(client.get("/api/vehicles", headers=R).json()) == 3)
        yaw = 0.2
        scene._on_gizmo(2, SimpleNamespace(position=(5.0, 30.0, 0.0),
                                           wxyz=(math.cos(yaw / 2), 0.0, 0.0,
                                                 math.sin(yaw / 2))))
        path = next(d for d in scene.proposal.drones if d.id == 2).path
        assert path.origin_m == (5.0, 30.0) and path.heading_rad == pytest.approx(yaw)
        assert "drone 2's path" in scene.proposal_md.content and not scene.apply_btn.disabled
        assert client.get("/api/formation", headers=R).json()["revision"] == 0  # not yet
        scene._submit(scene.proposal)  # the operator confirms
        wait_for(lambda: client.get("/api/formation", headers=R).json()["revision"] == 1)
        assert scene.proposal is None and "applied" in scene.result_md.content
        agent = {d.sysid: d.agent for d in fly.swarm.drones}[2]
        assert agent.path.heading_rad == pytest.approx(yaw, abs=1e-6)
    finally:
        fly.close()


def test_the_gains_panel_follows_an_edit_made_elsewhere_and_cannot_undo_it(client):
    """Issue 15: after the dashboard applied new gains, the scene's panel still showed the old
    ones, and "Apply gains" untouched applied them back: no diff, no confirm."""
    fly = Flying(client)
    scene = client.app.state.scene
    W = {"Authorization": f"Bearer {TOKEN}"}
    try:
        wait_for(lambda: len(client.get("/api/vehicles", headers=R).json()) == 3)
        old_slope = scene.slope.value
        gains = client.get("/api/formation", headers=R).json()["config"]["gains"]
        gains["consensus"]["slope_mps_per_m"] = 0.05
        r = client.put("/api/formation/gains", json={"gains": gains, "apply": True,
                                                     "base_revision": 0}, headers=W)
        assert r.status_code == 200 and r.json()["outcome"] == "applied"
        wait_for(lambda: scene.slope.value == 0.05)  # the untouched field follows revision 1
        scene._propose_gains()  # "Apply gains" untouched: nothing to apply
        assert scene.proposal is None and "nothing to apply" in scene.result_md.content
        scene.slope.value = old_slope  # an edit back to the old value: a proposal with a diff
        scene._propose_gains()
        assert scene.proposal is not None and "FORM_SLOPE: 0.05 →" in scene.proposal_md.content
        gains["consensus"]["slope_mps_per_m"] = 0.07  # meanwhile the dashboard applies again
        r = client.put("/api/formation/gains", json={"gains": gains, "apply": True,
                                                     "base_revision": 1}, headers=W)
        assert r.json()["revision"] == 2
        scene._submit(scene.proposal)  # made on revision 1: refused, not applied over 2
        wait_for(lambda: "refused" in scene.result_md.content)
        assert "made on revision 1" in scene.result_md.content
        assert client.get("/api/formation", headers=R).json()["revision"] == 2
        r = client.put("/api/formation/gains", json={"gains": gains, "apply": True,
                                                     "base_revision": 0}, headers=W)
        assert r.status_code == 409 and "revision 2 is running" in r.json()["detail"]
    finally:
        fly.close()


def _camera(ws) -> None:
    """What a viser client sends first: its camera (viser registers the client on it)."""
    ws.send_bytes(msgspec.msgpack.encode({
        "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0],
        "position": [0.0, 0.0, 100.0], "fov": 1.0, "near": 0.1, "far": 1000.0,
        "image_height": 480, "image_width": 640, "look_at": [0.0, 0.0, 0.0],
        "up_direction": [0.0, 0.0, 1.0]}))


def _click(ws, handle) -> None:
    """What a viser client sends when its user presses a button."""
    ws.send_bytes(msgspec.msgpack.encode({"type": "GuiUpdateMessage",
                                          "uuid": handle._impl.uuid,
                                          "updates": {"value": True}}))


def test_a_read_token_s_clicks_in_the_scene_never_reach_viser_an_operator_s_do(client):
    fly = Flying(client)
    scene = client.app.state.scene
    try:
        wait_for(lambda: len(client.get("/api/vehicles", headers=R).json()) == 3)
        scene.slope.value = 0.1  # as if the viewer had edited the number first
        with client.websocket_connect(f"/viser/ws?token={READ}",
                                      subprotocols=[PROTOCOL]) as ws:
            ws.receive_bytes()
            _camera(ws)  # allowed through: a viewer may look around
            wait_for(lambda: len(scene.server.get_clients()) >= 1)
            _click(ws, scene.apply_gains_btn)
            wait_for(lambda: client.get("/api/scene", headers=R).json()["proxied"][
                "refused_read_only"] >= 1)
        time.sleep(1.0)
        assert client.get("/api/formation", headers=R).json()["revision"] == 0
        assert scene.result_md.content == ""  # the click never reached the panel
        with client.websocket_connect(f"/viser/ws?token={TOKEN}",
                                      subprotocols=[PROTOCOL]) as ws:
            ws.receive_bytes()
            _camera(ws)
            wait_for(lambda: len(scene.server.get_clients()) >= 1)
            _click(ws, scene.apply_gains_btn)  # the same click by an operator reaches it: with
            # the gains untouched it has nothing to apply (issue 15: it used to re-apply them)
            wait_for(lambda: "nothing to apply" in scene.result_md.content, timeout_s=20.0)
        assert client.get("/api/formation", headers=R).json()["revision"] == 0
    finally:
        fly.close()


def _gui_seen(ws, until) -> tuple[dict, dict]:
    """Frames until ``until(labels)``: ({control label: props}, {gizmo name: props}); each
    frame's raw buffers checked whole (the read-only rewrite must carry them over)."""
    labels, gizmos = {}, {}
    end = time.monotonic() + 15
    while not until(labels, gizmos) and time.monotonic() < end:
        frame = ws.receive_bytes()
        size = int.from_bytes(frame[8:16], "little")
        inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + size],
                                                        max_output_size=1 << 26)
        lengths = msgspec.msgpack.decode(inner)["binaryBufferLengths"]
        offset = 16 + size
        for n in lengths:  # each buffer 8-byte aligned, as viser's client reads them
            offset += (8 - offset % 8) % 8 + n
        assert offset == len(frame)
        for m in window(frame):
            props = m.get("props") or {}
            if m.get("type", "").startswith("Gui") and "label" in props:
                labels[props["label"]] = props
            if m.get("type") == "TransformControlsMessage":
                gizmos[m["name"]] = props
    return labels, gizmos


def test_a_read_only_viewer_sees_every_control_and_gizmo_disabled(client):
    fly = Flying(client)
    try:
        wait_for(lambda: client.get("/api/scene", headers=R).json()["drones"] == 3)

        def complete(labels, gizmos):
            return "Apply gains" in labels and len(gizmos) == 3
        with client.websocket_connect(f"/viser/ws?token={READ}",
                                      subprotocols=[PROTOCOL]) as ws:
            labels, gizmos = _gui_seen(ws, complete)
        assert complete(labels, gizmos), (sorted(labels), sorted(gizmos))
        for name in ("Apply gains", "Apply proposal", "Consensus slope [1/s]", "k_e [1/s]"):
            assert labels[name]["disabled"] is True, name
        assert all(p[k] is True for p in gizmos.values()
                   for k in ("disable_axes", "disable_sliders", "disable_rotations"))
        with client.websocket_connect(f"/viser/ws?token={TOKEN}",
                                      subprotocols=[PROTOCOL]) as ws:
            labels, gizmos = _gui_seen(ws, complete)
        assert labels["Apply gains"]["disabled"] is False  # the operator's are live
        assert labels["Consensus slope [1/s]"]["disabled"] is False
        assert not any(p["disable_axes"] for p in gizmos.values())
    finally:
        fly.close()


def test_viser_s_own_port_answers_only_the_proxy_and_is_never_printed(capsys, client):
    import httpx
    import websockets.sync.client
    from websockets.exceptions import InvalidStatus

    port = client.app.state.scene.port
    assert f":{port}" not in capsys.readouterr().out
    r = httpx.get(f"http://127.0.0.1:{port}/")
    assert r.status_code == 403 and "viser" not in r.text.lower()
    with pytest.raises(InvalidStatus) as err:
        websockets.sync.client.connect(f"ws://127.0.0.1:{port}", subprotocols=[PROTOCOL])
    assert err.value.response.status_code == 403
    wrong = {"X-Fgcs-Proxy-Secret": "not-the-secret"}
    with pytest.raises(InvalidStatus):
        websockets.sync.client.connect(f"ws://127.0.0.1:{port}", subprotocols=[PROTOCOL],
                                       additional_headers=wrong)
