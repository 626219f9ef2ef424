"""guidance/ is the paper's maths only: numpy, scipy and the standard library's math."""

import ast
from pathlib import Path

ALLOWED = {"numpy", "scipy", "math", "dataclasses", "typing", "collections", "copy", "__future__",
           "guidance"}
ROOT = Path(__file__).resolve().parents[2] / "guidance"


def test_guidance_imports_no_io_library():
    bad = []
    for path in ROOT.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            bad += [f"{path.name}: {n}" for n in names if n.split(".")[0] not in ALLOWED]
    assert not bad, bad


def test_guidance_reads_no_clock():
    for path in ROOT.glob("*.py"):
        text = path.read_text()
        for needle in ("time.time", "perf_counter", "monotonic", "datetime"):
            assert needle not in text, f"{path.name} reads a clock ({needle})"
