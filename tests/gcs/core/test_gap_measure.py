"""The station's gap measurement across a stall of the drones' clocks.

A swarm (or SITL) on a loaded machine stalls: its clock stops for a while, then catches up in a
burst of ticks; every drone of it stalls alike. Here eight drones sit exactly abreast (x_bar =
v t on one shared clock), so the true gap is 0 at every instant; each drone's statuses reach
the station with its own delay (0-40 ms of wall time, the queueing of a busy loop). Whatever
the station reads across the stalls, no measured gap may come near the 1 m that decides
"converged": on this schedule the station's gaps reached 1.8 m before its comparison clock and
median (in CI: a formation holding 0.4 m read as unconverged at 80 s).
"""


import numpy as np

from formation.config import load_config
from gcs.core.fleet import Vehicle
from gcs.records.replay import replay_station
from tests import CONFIGS
from wire.messages import Flags, FormationStatus

CFG = CONFIGS / "default_8.yaml"
V_MPS = 15.0
RATE = 2.0  # drone s per wall s, between stalls
STATUS_S = 0.1  # drone s between statuses
ROUND_S = 0.1  # wall s between the station's relay rounds


def drone_clock(wall_s: np.ndarray) -> np.ndarray:
    """RATE x wall, stopped for 0.25 s of every 1.5 s, then caught up at 20x."""
    phase = wall_s % 1.5
    lag_wall = np.where(phase < 1.0, 0.0, np.where(phase < 1.25, phase - 1.0,
                                                  np.maximum(0.25 - (phase - 1.25) * 19, 0.0)))
    return RATE * (wall_s - lag_wall)


def test_a_shared_stall_does_not_read_as_a_gap():
    cfg = load_config(CFG)
    st = replay_station(cfg)
    rng = np.random.default_rng(7)
    wall = np.arange(0.0, 30.0, 0.0005)
    clock = drone_clock(wall)
    events = []  # (wall s at the station, sysid, stamp s)
    for k in np.arange(1, int(clock[-1] / STATUS_S)):
        sent_wall = wall[np.searchsorted(clock, k * STATUS_S)]  # the tick that crosses it
        for i in cfg.ids:
            events.append((sent_wall + rng.uniform(0.0, 0.040), i, k * STATUS_S))
    events += [(r, 0, 0.0) for r in np.arange(ROUND_S, wall[-1], ROUND_S)]
    for i in cfg.ids:
        st.fleet.vehicles[i] = Vehicle(i)
    for now_s, i, stamp_s in sorted(events):
        if i == 0:
            st._record_gap(now_s)
            continue
        msg = FormationStatus(round(stamp_s * 1000), 0, V_MPS * stamp_s, V_MPS * stamp_s, V_MPS,
                              0.0, 0.0, 0.0, 0.0, V_MPS, flags=Flags.ENGAGED).to_message()
        st._on_status(st.fleet.vehicles[i], msg, now_s)
    gaps = np.array([g for t, g in st.gap_history if t > 5.0])
    assert len(gaps) > 200
    assert gaps.max() < 0.5, (np.percentile(gaps, 95), gaps.max())
