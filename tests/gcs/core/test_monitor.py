"""The ground monitor from positions alone: x, phi and x_bar recomputed with ``guidance``, edge
errors against the closed form, and its states (waiting, capturing, converged, stalled)."""


import pymap3d
import pytest

from formation.config import load_config
from gcs.core.monitor import GroundMonitor
from tests import CONFIGS

CFG = load_config(CONFIGS / "delta_3.yaml")
V_MPS = 8.0
ORIGIN = {d.id: d.path.origin_m for d in CFG.drones}  # lines heading east


def _fly(monitor, behind_m: dict[int, float], seconds: float, only=None, hz=10.0):
    """Drones on their lines at V_MPS, ``behind_m`` back along them; one clock, 1 wall s =
    1 drone s. Returns the states seen."""
    home = (CFG.home.lat_deg, CFG.home.lon_deg, CFG.home.alt_m)
    states = []
    for k in range(int(seconds * hz)):
        t = 1.0 + k / hz  # wall 0 means "never seen" to the monitor
        for i in only or CFG.ids:
            ox, oy = ORIGIN[i]
            lat, lon, _ = pymap3d.enu2geodetic(ox + V_MPS * t - behind_m.get(i, 0.0), oy, 0.0,
                                               *home)
            monitor.on_position(i, round(t * 1000), lat, lon, t)
        states.append(monitor.update(t, set(only or CFG.ids)))
    return states


def test_abreast_drones_converge_and_the_track_is_the_closed_form():
    m = GroundMonitor(CFG)
    states = _fly(m, {}, 12.0)
    assert states[0] == "capturing" and states[-1] == "converged"  # once the window is full
    tr = m.tracks[2]
    assert tr.x_m == pytest.approx(V_MPS * 12.9, abs=0.01)  # x counts from its own origin
    assert tr.phi_m == pytest.approx(0.0, abs=0.01)
    assert m.max_gap_m() == pytest.approx(0.0, abs=0.05)


def test_a_drone_held_back_shows_as_its_edges_error_and_stalls():
    m = GroundMonitor(CFG, stall_s=10.0)
    states = _fly(m, {3: 6.0}, 25.0)
    assert m.edge_error_m[(2, 3)] == pytest.approx(6.0, abs=0.05)
    assert m.edge_error_m[(1, 2)] == pytest.approx(0.0, abs=0.05)
    assert states[-1] == "stalled" and "converging" in states


def test_a_drone_without_a_position_keeps_the_formation_waiting():
    m = GroundMonitor(CFG)
    assert set(_fly(m, {}, 3.0, only=[1, 2])) == {"waiting"}
    assert m.edge_error_m == {} and m.max_gap_m() is None
