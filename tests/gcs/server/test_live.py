"""The live stream over a real uvicorn server: a client that never reads does not delay a
client that does (each has its own newest-only slot and its own sender task)."""

import base64
import itertools
import os
import socket
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import uvicorn
from websockets.sync.client import connect

from gcs.server.app import create_app
from gcs.server.settings import Settings
from tests.gcs.server.test_api import TOKEN, Flying

CONFIG = Path(__file__).resolve().parents[3] / "configs" / "default_8.yaml"
HZ = 20.0
SECONDS = 4.0  # measured after the stalled client's socket is full


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning"))
    serving = threading.Thread(target=server.run)
    serving.start()
    while not server.started:
        time.sleep(0.05)
    fly = Flying(SimpleNamespace(app=app), config=CONFIG)  # 8 drones: ~10 kB per state
    url = f"ws://127.0.0.1:{port}/ws?token={TOKEN}"
    try:
        time.sleep(2.0)  # the drones are heard
        stalled = stalled_client(port)  # handshakes, then never reads a byte
        got, sizes, slow = [], [], []
        stalled_at = 30.0  # give up waiting for the stall after this
        with connect(url, max_size=None) as reader:
            start = time.monotonic()
            while (t := time.monotonic() - start) < stalled_at + SECONDS:
                sizes.append(len(reader.recv(timeout=2.0)))
                got.append(t)
                if not slow:
                    slow = [c for c in app.state.hub.clients if c.dropped > 0]
                    if slow:
                        stalled_at = t
        stalled.close()
    finally:
        fly.close()
        server.should_exit = True
        serving.join(timeout=20)
    assert slow, "the stalled client should have skipped states (newest-only slot)"
    after = [t for t in got if t > stalled_at]  # once the stalled socket is full
    rate = len(after) / (got[-1] - stalled_at)
    assert rate > 0.8 * HZ, f"the reading client got {rate:.1f} states/s"
    assert max(b - a for a, b in itertools.pairwise(got)) < 0.5  # never held up
    assert min(sizes) > 5000  # big enough states that the stalled socket really fills
