"""What the suite shares: the repository's root and its configs, the `fgcs` console script
installed beside the Python that runs the tests (the venv's, whatever PATH says), and a free
loopback TCP port."""

import socket
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
FGCS = str(Path(sys.executable).with_name("fgcs"))


def free_tcp_port() -> int:
    """A TCP port free on 127.0.0.1 now (the OS picks it)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
