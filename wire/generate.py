"""Generate ``wire/formation_dialect.py`` from ``formation.xml`` with pymavlink's mavgen.

The XML includes ardupilotmega.xml, which mavgen resolves next to the including file: the
definitions shipped with the installed pymavlink are copied beside ours in a temporary folder,
so generation is offline and pinned to the pymavlink in use.
Run: ``python -m wire.generate``.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import pymavlink
from pymavlink.generator import mavgen

HERE = Path(__file__).resolve().parent
XML = HERE / "formation.xml"
MODULE = HERE / "formation_dialect.py"


def generate(xml: Path = XML, out: Path = MODULE) -> Path:
    """Run mavgen (MAVLink 2, Python 3, validated) on ``xml``; write the module to ``out``."""
    shipped = Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for f in shipped.glob("*.xml"):
            shutil.copy(f, work / f.name)
        shutil.copy(xml, work / xml.name)
        opts = mavgen.Opts(str(work / "generated"), wire_protocol="2.0", language="Python3",
                           validate=True)
        if not mavgen.mavgen(opts, [str(work / xml.name)]):
            raise RuntimeError(f"mavgen failed on {xml}")
        shutil.copy(work / "generated.py", out)
    return out


if __name__ == "__main__":
    print(f"wrote {generate()}", file=sys.stderr)
