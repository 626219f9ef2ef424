"""The live stream over a real uvicorn server: a client that never reads does not delay a
client that does (each has its own newest-only slot and its own sender task).

The drones fly in a process of their own (`fgcs sim swarm`), so this process holds only the
server and the reading client: what the reader gets is judged against what the hub published
meanwhile, not against a rate the machine's load decides (the schedule's own rule, a late
tick run rather than lost, is tested in tests/wire/test_loop.py)."""

import base64
import itertools
import os
import socket
import subprocess
import threading
import time

import uvicorn
from websockets.sync.client import connect

from gcs.server.app import create_app
from gcs.server.settings import Settings
from tests import CONFIGS, FGCS, free_tcp_port
from tests.gcs.server.test_api import TOKEN, wait_for

CONFIG = CONFIGS / "default_8.yaml"
HZ = 20.0
SECONDS = 4.0  # measured after the stalled client's socket is full



def stalled_client(port: int) -> socket.socket:
    """A WebSocket client that completes the handshake and then never reads: its 4 kB
    receive buffer fills and the server's sends to it block."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall((f"GET /ws?token={TOKEN} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                  f"Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                  "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock


def test_a_stalled_client_never_holds_up_a_reading_one():
    app = create_app(Settings(config_path=CONFIG, links=["udpin:127.0.0.1:0"], token=TOKEN,
                              record_dir=None, live_hz=HZ, viser=False))
    port = free_tcp_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning"))
    serving = threading.Thread(target=server.run)
    serving.start()
    while not server.started:
        time.sleep(0.05)
    station_port = app.state.bound[1]
    fly = subprocess.Popen([FGCS, "sim", "swarm", str(CONFIG), "--gcs",  # 8 drones: ~10 kB
                            f"udp:127.0.0.1:{station_port}", "--duration", "120"],  # a state
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    url = f"ws://127.0.0.1:{port}/ws?token={TOKEN}"
    try:
        wait_for(lambda: len(app.state.station.vehicles) == 8, 60.0)  # the drones are heard
        hub = app.state.hub
        stalled = stalled_client(port)  # handshakes, then never reads a byte
        wait_for(lambda: len(hub.clients) == 1)
        (stuck,) = hub.clients
        got, sizes = [], []
        full_at = None  # when the stalled client's sends stopped going through
        last_sent, since_s, since_ticks = stuck.sent, 0.0, hub.ticks
        with connect(url, max_size=None) as reader:
            start = time.monotonic()
            while (t := time.monotonic() - start) < (full_at or 30.0) + SECONDS:
                sizes.append(len(reader.recv(timeout=2.0)))
                got.append(t)
                if full_at is None:
                    if stuck.sent != last_sent:
                        last_sent, since_s, since_ticks = stuck.sent, t, hub.ticks
                    elif t - since_s > 1.0 and hub.ticks - since_ticks >= 10:
                        full_at, published = t, hub.ticks  # a second of states not sent
            published = hub.ticks - published if full_at else 0  # offered since it filled
        stalled.close()
    finally:
        fly.terminate()
        assert fly.wait(timeout=20) in (0, -15), fly.stderr.read()
        server.should_exit = True
        serving.join(timeout=20)
    assert full_at is not None, "the stalled client's socket never filled"
    assert stuck.dropped >= published  # it skipped everything from then on
    after = [t for t in got if t > full_at]
    assert len(after) >= published - 2, f"the reader got {len(after)} of {published} states"
    assert max(b - a for a, b in itertools.pairwise(got)) < 0.5  # never held up
    assert min(sizes) > 5000  # big enough states that the stalled socket really fills
