"""`fgcs` as a user runs it: the installed console script, real files, real exit codes."""

import json
import signal
import subprocess
import time

import pytest

from tests import FGCS, ROOT


def fgcs(*args, cwd=ROOT):
    return subprocess.run([FGCS, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_simulate_prints_summary_and_writes_csv(tmp_path):
    out = tmp_path / "run.csv"
    r = fgcs("simulate", "configs/delta_3.yaml", "--duration", "60", "--seed", "2",
             "--output", str(out), "--log-every", "5")
    assert r.returncode == 0, r.stderr
    assert "scenario delta_3  seed 2  drones 3" in r.stdout
    assert "for good after:" in r.stdout and "max |omega|" in r.stdout
    lines = out.read_text().splitlines()
    assert lines[0] == "t_s,drone,x_m,y_m,heading_rad,x,x_bar,phi,gamma,amplitude,e," \
                       "x_bar_dot_d,omega"
    assert len(lines) == 1 + 3 * (6000 // 5 + 1)


def test_ctrl_c_while_the_csv_is_written_leaves_the_old_file_and_no_part(tmp_path):
    """240 000 rows take seconds to write: the signal lands while the part file grows."""
    out, part = tmp_path / "run.csv", tmp_path / ".run.part.csv"
    out.write_text("the last run's rows\n")
    proc = subprocess.Popen([FGCS, "simulate", "configs/default_8.yaml", "--duration", "300",
                             "--log-every", "1", "--output", str(out)], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while not part.exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.005)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "stopped by Ctrl-C" in err and "Traceback" not in err, err
    assert out.read_text() == "the last run's rows\n"
    assert not part.exists()


def test_simulate_json_summary():
    r = fgcs("simulate", "configs/default_8.yaml", "--duration", "100", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["drones"] == 8 and s["converged_below_1m_at_s"] < 100


def test_invalid_config_exits_2_naming_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text((ROOT / "configs/delta_3.yaml").read_text().replace(
        "edges: [[1, 2], [2, 3]]", "edges: [[1, 2], [2, 7]]"))
    r = fgcs("simulate", str(bad))
    assert r.returncode == 2
    assert "graph.edges[1]: drone 7 is not in drones" in r.stderr
    assert r.stdout == ""  # nothing ran


def test_a_curve_law_is_refused_where_a_stock_autopilot_or_a_lone_agent_would_fly_it(tmp_path):
    # the meeting law needs each drone's speed curve, which only the simulator measures: the
    # stock path (arduplane_3's drones, the standalone agent) refuses it before starting
    cfg = tmp_path / "meeting.yaml"
    cfg.write_text((ROOT / "configs/arduplane_3.yaml").read_text().replace(
        "law: rearmost", "law: meeting"))
    assert "law: meeting" in cfg.read_text()
    for args in (["station", "--config", str(cfg), "--duration", "1"],
                 ["sim", "swarm", str(cfg), "--duration", "1"],
                 ["agent", "--config", str(cfg), "--sysid", "1", "--autopilot",
                  "udpin:127.0.0.1:0", "--station", "udpout:127.0.0.1:9"]):
        r = fgcs(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert "gains.consensus.law: 'meeting' plans on each drone's speed curve" in r.stderr
    # and the shipped config of that law, for the lone agent, which has no curve either
    r = fgcs("agent", "--config", str(ROOT / "configs/wind_mismatch_8_meeting.yaml"), "--sysid",
             "1", "--autopilot", "udpin:127.0.0.1:0", "--station", "udpout:127.0.0.1:9")
    assert r.returncode == 2 and "plans on each drone's speed curve" in r.stderr, r.stderr


@pytest.mark.parametrize("args", [["--log-every", "0"], ["--duration", "-5"]])
def test_bad_arguments_exit_2(args):
    r = fgcs("simulate", "configs/delta_3.yaml", *args)
    assert r.returncode == 2 and "error:" in r.stderr


def test_cycle_warning_is_printed(tmp_path):
    cyc = tmp_path / "cyc.yaml"
    cyc.write_text((ROOT / "configs/delta_3.yaml").read_text().replace(
        "edges: [[1, 2], [2, 3]]", "edges: [[1, 2], [2, 3], [3, 1]]"))
    r = fgcs("simulate", str(cyc), "--duration", "5")
    assert r.returncode == 0 and "warning: graph.edges: the graph has cycles" in r.stderr


def test_schema_command(tmp_path):
    r = fgcs("schema")
    assert r.returncode == 0
    schema = json.loads(r.stdout)
    assert schema["title"] == "FormationConfig"
    r = fgcs("schema", "--output", str(tmp_path / "s.json"))
    assert json.loads((tmp_path / "s.json").read_text()) == schema


def test_reproduce_writes_the_figures(tmp_path):
    r = fgcs("reproduce", "--out", str(tmp_path / "figs"))
    assert r.returncode == 0, r.stderr
    for name in ("fig_A", "fig_sim_paper", "fig_sim_default", "problem_fig"):
        png = tmp_path / "figs" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000


def test_a_reader_that_goes_away_ends_the_output_without_a_traceback():
    proc = subprocess.Popen([FGCS, "schema"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # gone before it writes (it is still starting): `fgcs schema | head`
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Traceback" not in err and "BrokenPipeError" not in err
