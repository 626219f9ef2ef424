"""The tree is laid out as it is deployed, bottom to top, and no import runs back up.

guidance (the paper's maths) < formation (the config schema) < wire (dialect, codec, messages,
parameters, link transports) < airborne (what runs on a drone or its companion computer) <
sim (batch simulator, simulated vehicles and autopilots) < gcs (the station). Inside gcs the
core and the records never reach the server; only the CLI may start a simulator.
"""

import ast

from tests import ROOT

LAYERS = ("guidance", "formation", "wire", "airborne", "sim", "gcs")
CLI = {"gcs/cli.py", "gcs/cli_records.py", "gcs/cli_sweep.py"}


def _imports(package: str):
    """(file relative to the root, imported module) for every import, lazy ones included."""
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                for a in node.names:
                    yield rel, a.name
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                yield rel, node.module


def test_every_layer_imports_only_layers_below_it():
    bad = []
    for rank, layer in enumerate(LAYERS):
        for rel, mod in _imports(layer):
            top = mod.split(".")[0]
            if top in LAYERS and LAYERS.index(top) > rank and rel not in CLI:
                bad.append(f"{rel} imports {mod}")
    assert not bad, bad


def test_the_station_imports_nothing_of_the_simulator_but_in_its_cli():
    bad = [f"{rel}: {mod}" for rel, mod in _imports("gcs")
           if mod.split(".")[0] == "sim" and rel not in CLI]
    assert not bad, bad


def test_the_airborne_side_needs_neither_the_simulator_nor_the_station():
    bad = [f"{rel}: {mod}" for rel, mod in _imports("airborne")
           if mod.split(".")[0] in ("sim", "gcs")]
    assert not bad, bad


def test_the_wire_layer_imports_only_guidance_and_the_config():
    bad = [f"{rel}: {mod}" for rel, mod in _imports("wire")
           if mod.split(".")[0] in LAYERS and mod.split(".")[0] not in ("guidance", "formation",
                                                                        "wire")]
    assert not bad, bad


def test_the_station_core_and_records_never_import_the_server():
    bad = [f"{rel}: {mod}" for part in ("gcs/core", "gcs/records")
           for rel, mod in _imports(part) if mod.startswith("gcs.server")]
    assert not bad, bad


def test_the_paper_maths_imports_nothing_of_ours_and_no_io():
    bad = [f"{rel}: {mod}" for rel, mod in _imports("guidance")
           if mod.split(".")[0] in LAYERS[1:] or mod.split(".")[0] in ("socket", "asyncio",
                                                                       "pymavlink", "time")]
    assert not bad, bad


def test_the_rules_see_every_package():
    """A new top-level package must be placed in LAYERS, or the rules above would skip it."""
    ours = {p.parent.name for p in ROOT.glob("*/__init__.py")} - {"tests", "benchmarks"}
    assert ours == set(LAYERS), ours ^ set(LAYERS)
