"""The Sessions card's sweeps: the station lists fgcs sweep's results folders (progress from
the chunk files) and serves their reports, reading the folders alone."""


import yaml
from fastapi.testclient import TestClient

from gcs.server.app import create_app
from gcs.server.settings import Settings
from sim.sweep.report import write_report
from sim.sweep.runner import run_sweep
from sim.sweep.spec import load_sweep
from tests import CONFIGS
from tests.gcs.server.test_api import DELTA, READ, TOKEN


def test_sweeps_are_listed_with_their_progress_and_report(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump({"name": "tiny", "description": "two seeds",
                                    "base": str(CONFIGS / "delta_3.yaml"), "duration_s": 5,
                                    "seeds": 4, "chunk_runs": 1}))
    res = run_sweep(load_sweep(spec), tmp_path / "sweeps" / "tiny", progress=False,
                    say=lambda s: None)
    (res.chunk_dir / "chunk-00003.parquet").unlink()  # as if stopped before the last chunk
    (tmp_path / "sweeps" / "junk").mkdir()  # not a sweep: ignored
    app = create_app(Settings(config_path=DELTA, links=["udpin:127.0.0.1:0"], token=TOKEN,
                              read_token=READ, record_dir=None, viser=False,
                              sweep_dir=tmp_path / "sweeps"))
    with TestClient(app) as c:
        assert c.get("/api/sweeps").status_code == 401
        (s,) = c.get(f"/api/sweeps?token={READ}").json()
        assert (s["folder"], s["name"], s["base"], s["description"]) == (
            "tiny", "tiny", "delta_3", "two seeds")
        assert (s["runs"], s["runs_done"], s["chunks"], s["chunks_done"]) == (4, 3, 4, 3)
        assert s["report"] is False
        r = c.get(f"/api/sweeps/tiny/report?token={READ}")
        assert r.status_code == 404 and "no report yet" in r.json()["detail"]
        assert str(tmp_path) not in r.json()["detail"]
        write_report(res.out)
        page = c.get(f"/api/sweeps/tiny/report?token={READ}")
        assert page.status_code == 200 and "<h1>Sweep tiny</h1>" in page.text
        assert c.get(f"/api/sweeps?token={READ}").json()[0]["report"] is True
        for bad in ("nope", "..", "%2e%2e%2fsweeps"):
            assert c.get(f"/api/sweeps/{bad}/report?token={READ}").status_code == 404, bad
