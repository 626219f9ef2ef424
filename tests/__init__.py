"""Paths the suite shares: the repository's root and the `fgcs` console script installed beside
the Python that runs the tests (the venv's, whatever PATH says)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FGCS = str(Path(sys.executable).with_name("fgcs"))
