"""DESIGN's dependency directions: sim reaches the station only over MAVLink."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _imports(package: str):
    for path in (ROOT / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                yield path, [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                yield path, [node.module]


def test_sim_imports_only_the_protocol_of_gcs():
    bad = [f"{p.name}: {n}" for p, names in _imports("sim") for n in names
           if n.split(".")[0] == "gcs" and not n.startswith("gcs.protocol")]
    assert not bad, bad


def test_protocol_imports_nothing_else_of_gcs():
    bad = [f"{p.name}: {n}" for p, names in _imports("gcs/protocol") for n in names
           if n.split(".")[0] == "gcs" and not n.startswith("gcs.protocol")]
    assert not bad, bad
