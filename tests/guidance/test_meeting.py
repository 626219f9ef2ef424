"""The meeting law: the bound's plan in closed form, and its estimates' propagation."""

import numpy as np
import pytest

from guidance.consensus import NeighbourValues, make_consensus
from guidance.graph import EdgeLayout
from guidance.meeting import COLUMNS, HI, LO, RATE_F, TAU, V_MIN, F, R, model_speed

CHAIN = [(0, 1), (1, 2), (2, 3)]
V, FLOOR, H = 8.0, 3.0, 13.0


def _law(n, edges, top, cap, horizon_s=H, lag_s=0.0):
    """A meeting law whose drones' curves are straight from ``cap`` (at the floor) to
    ``top`` (at v): achieved = cap + (model - floor) (top - cap) / (v - floor)."""
    lay = EdgeLayout(n, edges)
    law = make_consensus("meeting", lay, V, 2.0, FLOOR, 0.06, damping_s=5.0,
                         horizon_s=horizon_s, lag_s=lag_s)
    law.set_curves(np.array([FLOOR, V]), np.vstack([cap, top]))
    return law


def _tick(law, x_bar, rate, dt_s=0.01, rho=None):
    """One tick with the simulator's zero-delay relay (last tick's estimates, split
    horizon), as sim.simulator relays them."""
    lay = law.layout
    other = lay.other
    echo = lay.other_ext[law.via[other]] == lay.owner[:, None]
    nb = NeighbourValues(x_bar[other], plan=law.est[other], plan_echo=echo)
    return law.desired(x_bar, rate, nb, dt_s, rho)


def _achieved(law, model):
    m, a = law.curves
    cols = np.arange(model.size)
    frac = (model - m[0]) / (m[-1] - m[0])
    return a[0, cols] + frac * (a[-1, cols] - a[0, cols])


def test_two_drones_meet_at_the_bound_time_the_front_at_its_cap_the_rear_at_its_top():
    top, cap = np.array([6.0, 7.0]), np.array([4.0, 5.0])
    law = _law(2, [(0, 1)], top, cap)
    x_bar = np.array([100.0, 0.0])  # drone 0 ahead by 100 m
    for _ in range(5):  # the copies cross the edge, then tau, then lo and hi from it
        out = _tick(law, x_bar, np.array([5.0, 5.0]), dt_s=1e-9)
    tau = 100.0 / (7.0 - 4.0)  # D / (top_behind - cap_ahead), as sim.bounds reads it
    assert law.tau == pytest.approx([tau, tau])
    assert law.meet == pytest.approx([100.0 + 4.0 * tau] * 2)
    assert _achieved(law, out) == pytest.approx([4.0, 7.0])  # its cap, its top
    assert out == pytest.approx([FLOOR, V])


def test_on_a_chain_every_drone_holds_the_extremes_and_all_arrive_together():
    top = np.array([7.0, 6.5, 8.0, 7.5])
    cap = np.array([4.5, 4.0, 5.0, 4.8])
    law = _law(4, CHAIN, top, cap)
    x_bar = np.array([30.0, 60.0, -20.0, 10.0])
    rate = np.array([6.0, 5.0, 7.0, 6.5])
    for _ in range(8):  # tau crosses the chain (3 hops), then lo and hi computed from it
        out = _tick(law, x_bar, rate, dt_s=1e-9)
    est = law.est
    assert est[:, F] == pytest.approx([60.0] * 4)
    assert est[:, RATE_F] == pytest.approx([5.0] * 4)  # the front's own rate rides along
    assert est[:, R] == pytest.approx([-20.0] * 4)
    assert est[:, V_MIN] == pytest.approx([6.5] * 4)
    # the binding pair: front drone 1 at its cap (4.0) against drone 0 (7.0 at top, 30 m)
    # or against the rear drone 2 (8.0, 80 m): 80 / 4 = 20 s; 30 / 3 = 10 s
    own = np.maximum((60.0 - x_bar) / (top - 4.0), (x_bar + 20.0) / (8.0 - cap))
    assert est[:, TAU] == pytest.approx([max(own.max(), H)] * 4)
    tau = est[0, TAU]
    assert est[:, LO] == pytest.approx([(x_bar + cap * tau).max()] * 4)
    assert est[:, HI] == pytest.approx([(x_bar + top * tau).min()] * 4)
    achieved = _achieved(law, out)
    # every drone asked for what takes it to the one meeting point in tau
    assert x_bar + achieved * tau == pytest.approx([law.meet[0]] * 4)
    assert np.all(achieved >= cap - 1e-9) and np.all(achieved <= top + 1e-9)


def test_a_front_that_falls_back_is_forgotten_within_the_graphs_diameter():
    # split horizon: no copy of the old front circulates between drones 1 and 2
    law = _law(4, CHAIN, np.full(4, 7.0), np.full(4, 4.0))
    x_bar = np.array([80.0, 0.0, 10.0, 5.0])
    for _ in range(5):
        _tick(law, x_bar, np.zeros(4), dt_s=1e-9)
    assert law.est[:, F] == pytest.approx([80.0] * 4)
    x_bar[0] = -50.0  # the front is now the rear
    for _ in range(5):  # each drone's own value replaces its old copy, one hop a tick
        _tick(law, x_bar, np.zeros(4), dt_s=1e-9)
    assert law.est[:, F] == pytest.approx([10.0] * 4)
    assert law.est[:, R] == pytest.approx([-50.0] * 4)


def test_once_met_the_pack_closes_on_the_rear_moving_at_the_slowest_top_speed():
    top, cap = np.array([6.0, 7.0]), np.array([4.0, 5.0])
    law = _law(2, [(0, 1)], top, cap, lag_s=5.0)
    x_bar, rate = np.array([1.3, 0.0]), np.array([6.0, 6.2])
    for _ in range(5):
        out = _tick(law, x_bar, rate, dt_s=1e-9)
    # y = x_bar + 5 rate = 31.3, 31.0: 0.1 s to meet, so tau is the floor H
    assert law.tau == pytest.approx([H, H])
    # the rear's x_bar extrapolated at V_min (6.0 m/s), not at its own 6.2: 30 m
    assert law.meet == pytest.approx([30.0 + 6.0 * H] * 2)
    # slope 1 / H about it: each drone V_min less its own y ahead of that point over H
    assert _achieved(law, out) == pytest.approx([6.0 - 1.3 / H, 6.0 - 1.0 / H])


def test_a_top_speed_the_curve_reads_too_high_is_replaced_by_what_the_drone_flies_at_a_0():
    # drone 1's curve says 7 m/s at the top; flown at A = 0 (asked v) it makes rho v = 6.6
    top, cap = np.array([6.0, 7.0]), np.array([4.0, 5.0])
    law = _law(2, [(0, 1)], top, cap)
    law.curve_s = 1.0
    rho = np.array([6.0 / V, 6.6 / V])
    x_bar, rate = np.array([0.0, -400.0]), np.array([4.0, 6.6])  # drone 1 far behind: at its top
    seen = []
    for _ in range(1200):  # 12 s of 10 ms ticks, each drone where its rate takes it
        out = _tick(law, x_bar, rate, dt_s=0.01, rho=rho)
        seen.append(law.top.copy())
        x_bar = x_bar + rate * 0.01
    assert out[1] == pytest.approx(V)  # it flies at A = 0 throughout
    seen = np.array(seen)
    # the curve's top until 10 s at A = 0 after curve_s (1 s), then rho v; drone 0's, within
    # 0.1 m/s of its curve, is never touched
    assert seen[1050, 1] == 7.0 and seen[-1, 1] == pytest.approx(6.6)
    assert np.all(seen[:, 0] == 6.0)
    assert law.est[:, V_MIN] == pytest.approx([6.0, 6.0])


def test_model_speed_inverts_each_drones_curve_and_clamps_to_its_ends():
    model = np.array([[4.0, 4.0], [6.0, 6.0], [8.0, 8.0]])
    achieved = np.array([[3.0, 3.5], [5.0, 5.0], [7.0, 5.0]])  # drone 1 flat above 6 m/s
    assert model_speed(np.array([4.0, 4.25]), model, achieved) == pytest.approx([5.0, 5.0])
    assert model_speed(np.array([2.0, 9.0]), model, achieved) == pytest.approx([4.0, 8.0])
    # inside a flat stretch the least model speed that gives it; at the top, v
    flat = np.array([[3.0], [5.0], [5.0], [6.0]])  # flat from model 5 to 6 m/s
    assert model_speed(np.array([5.0]), np.array([[4.0], [5.0], [6.0], [8.0]]),
                       flat) == pytest.approx([5.0])
    assert model_speed(np.array([7.0, 5.0]), model, achieved) == pytest.approx([8.0, 8.0])


def test_speed_curves_are_checked_before_any_tick():
    law = make_consensus("meeting", EdgeLayout(2, [(0, 1)]), V, 2.0, FLOOR, 0.06)
    with pytest.raises(ValueError, match="no speed curves"):
        _tick(law, np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="speed curves of shape"):
        law.set_curves(np.array([FLOOR, V]), np.ones((2, 3)))
    with pytest.raises(ValueError, match="increasing"):
        law.set_curves(np.array([V, FLOOR]), np.ones((2, 2)))
    law.set_curves(np.array([FLOOR, V]), np.ones((2, 2)))
    with pytest.raises(ValueError, match="no neighbour plan estimates"):
        law.desired(np.zeros(2), np.zeros(2), NeighbourValues(np.zeros(2)), 0.01)
    assert law.est.shape == (2, COLUMNS)
