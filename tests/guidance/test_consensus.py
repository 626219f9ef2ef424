"""Consensus: Theorem 1 on single integrators, the flown sign, and the rearmost law."""

import numpy as np
import pytest

from guidance.consensus import (
    NeighbourValues,
    PaperConsensus,
    RearmostConsensus,
    advance_estimate,
    make_consensus,
    semi_line,
)
from guidance.graph import EdgeLayout, has_cycle, is_connected, laplacian

TREE = [(0, 1), (1, 2), (2, 3), (2, 4), (3, 5), (4, 6), (5, 7)]  # the paper's tree, 0-based


def test_semi_line_matches_definition():
    s = np.array([-3.0, 0.0, 0.5, 1.0, 2.0, 9.0])
    out = semi_line(s, 0.5, 2.5, 2.0)
    ref = [0.5 if x <= 0 else 2.5 if x >= 2.0 else (2.5 - 0.5) / 2.0 * x + 0.5 for x in s]
    assert np.allclose(out, ref)


def test_theorem_1_single_integrators_printed_sign_converge_to_max():
    # mas: x_dot = sat(-L x) (printed sign, single-integrator frame): all reach x_max(0), u -> 0
    rng = np.random.default_rng(2)
    lap = laplacian(8, TREE)
    x = rng.uniform(0, 100, 8)
    x_max = x.max()
    dt = 0.01
    for _ in range(60000):
        u = semi_line(-(lap @ x), 0.0, 2.0, 5.0)
        x = x + dt * u
    assert np.ptp(x) < 1e-3
    assert x.mean() == pytest.approx(x_max, abs=1e-3)  # Remark rem_ustar
    assert np.abs(u).max() < 1e-3


def test_flown_sign_converges_on_the_rearmost():
    # eq: dot_x_d with e = sum(x_i - x_j): the drone ahead slows; consensus on the minimum
    rng = np.random.default_rng(5)
    lay = EdgeLayout(8, TREE)
    v, eps = 8.0, 5.4
    law = PaperConsensus(lay, v, eps, slope=0.07)
    xb = rng.uniform(0, 100, 8)
    x_min0 = xb.min()
    dt, steps = 0.1, 40000  # 4000 s: the tree's slowest mode is a few hundred seconds
    for _ in range(steps):
        xd = law.desired(xb, None, NeighbourValues(xb[lay.other]), dt)
        assert np.all(xd >= eps - 1e-12) and np.all(xd <= v + 1e-12)  # xd_sat
        xb = xb + dt * xd
    assert np.ptp(xb) < 1e-3
    # the rearmost flew at v throughout
    assert xb.min() == pytest.approx(x_min0 + v * steps * dt, abs=1e-6)


def test_printed_sign_diverges_in_the_flown_frame():
    # NOTES erratum 3: feeding sum(x_j - x_i) into eq: dot_x_d slows the drones behind
    lap = laplacian(8, TREE)
    rng = np.random.default_rng(1)
    xb = rng.uniform(0, 10, 8)
    spread0 = np.ptp(xb)
    for _ in range(2000):
        xb = xb + 0.05 * (8.0 - semi_line(-(lap @ xb), 0.0, 8.0 - 5.4, (8.0 - 5.4) / 0.07))
    assert np.ptp(xb) > 5 * spread0


def _slow_paper_law(xb, edges, v, eps, slope):
    """Per-drone version written from the paper (x_consensus, eq: dot_x_d, semi_line)."""
    out = []
    for i in range(len(xb)):
        e = sum(xb[i] - xb[j] for a, b in edges for (s, j) in ((a, b), (b, a)) if s == i)
        tau_h = v - eps  # k_u = 1
        r = tau_h / slope
        sat = 0.0 if e <= 0 else tau_h if e >= r else tau_h / r * e
        out.append(v - sat)
    return np.array(out)


def test_paper_law_vectorised_matches_per_drone_version():
    rng = np.random.default_rng(4)
    lay = EdgeLayout(8, TREE)
    law = PaperConsensus(lay, 8.0, 5.37, 0.07)
    for _ in range(20):
        xb = rng.uniform(0, 80, 8)
        got = law.desired(xb, None, NeighbourValues(xb[lay.other]), 0.01)
        assert np.allclose(got, _slow_paper_law(xb, TREE, 8.0, 5.37, 0.07))


def test_stale_neighbours_are_left_out_of_e():
    lay = EdgeLayout(3, [(0, 1), (0, 2)])
    law = PaperConsensus(lay, 8.0, 5.4, 0.07)
    xb = np.array([10.0, 0.0, 5.0])
    fresh = np.array([True, False, True, True])  # drone 0's entry for drone 2 is stale
    law.desired(xb, None, NeighbourValues(xb[lay.other], fresh), 0.01)
    assert law.e[0] == pytest.approx(10.0)  # only the fresh neighbour 1


def _run_rearmost(lay, xb, ticks, dt=0.01, v=8.0, rate=None):
    law = RearmostConsensus(lay, v, 5.5, 0.12)
    rate = np.full(lay.n, v) if rate is None else rate
    for _ in range(ticks):
        rear, age = advance_estimate(law.rear[lay.other], law.rear_rate[lay.other],
                                     law.rear_age[lay.other], dt, v)
        nb = NeighbourValues(xb[lay.other], None, rear, law.rear_rate[lay.other], age)
        xd = law.desired(xb, rate, nb, dt)
        last = xb
        xb = xb + rate * dt
    return law, last, xd


def test_rearmost_estimate_reaches_every_drone_within_the_diameter():
    lay = EdgeLayout(8, TREE)
    xb = np.array([50.0, 40.0, 30.0, 20.0, 60.0, 70.0, 80.0, 10.0])  # drone 7 is rearmost
    law, xb, xd = _run_rearmost(lay, xb, ticks=8)
    assert np.allclose(law.rear, xb[7], atol=1e-9)
    assert np.allclose(law.e, xb - xb[7])
    assert xd[7] == 8.0  # the rearmost flies at v
    assert np.all(xd[:7] < 8.0)


def test_rearmost_law_stays_within_bounds():
    lay = EdgeLayout(8, TREE)
    rng = np.random.default_rng(0)
    _, _, xd = _run_rearmost(lay, rng.uniform(0, 100, 8), ticks=20)
    assert np.all(xd >= 5.5) and np.all(xd <= 8.0)


def test_old_estimates_are_dropped_after_max_age():
    lay = EdgeLayout(2, [(0, 1)])
    law = RearmostConsensus(lay, 8.0, 5.5, 0.12, max_age_s=1.0)
    xb = np.array([10.0, 20.0])
    phantom = NeighbourValues(xb[lay.other], None, np.array([0.0, 0.0]), np.full(2, 8.0),
                              np.array([1.5, 0.5]))  # entry k belongs to drone k here
    law.desired(xb, np.full(2, 8.0), phantom, 0.01)
    assert law.rear[1] == 0.0  # drone 1 accepts the 0.5 s-old value
    assert law.rear[0] == 10.0  # drone 0 drops the 1.5 s-old one and uses its own


def test_copies_advance_at_least_at_v():
    rear, age = advance_estimate(np.array([10.0]), np.array([5.0]), np.array([0.2]), 0.5, 8.0)
    assert rear[0] == 14.0 and age[0] == pytest.approx(0.7)
    rear, _ = advance_estimate(np.array([10.0]), np.array([9.0]), np.array([0.0]), 0.5, 8.0)
    assert rear[0] == 14.5


def test_graph_checks():
    assert is_connected(8, TREE) and not has_cycle(8, TREE)
    assert not is_connected(4, [(0, 1), (2, 3)])
    assert has_cycle(3, [(0, 1), (1, 2), (2, 0)])
    lay = EdgeLayout(3, [(0, 1), (1, 2)])
    assert lay.neighbour_min(np.array([5.0, 1.0, 7.0, 2.0])).tolist() == [5.0, 1.0, 2.0]
    assert lay.neighbour_sum(np.ones(4)).tolist() == [1.0, 2.0, 1.0]


def test_unknown_law_is_refused():
    with pytest.raises(ValueError, match="unknown consensus law 'pid'"):
        make_consensus("pid", EdgeLayout(1, []), 8.0, 5.0, 5.0, 0.1)


def test_rearmost_integral_is_signed_bounded_and_unwinds_at_the_rear():
    from guidance.consensus import NeighbourValues, RearmostConsensus
    from guidance.graph import EdgeLayout

    lay = EdgeLayout(2, [(0, 1)])  # drone 0 ahead of drone 1 by 10 m
    law = RearmostConsensus(lay, v=8.0, floor=5.0, slope=0.1, k_i=0.05)
    x_bar = np.array([110.0, 100.0])
    rate = np.array([8.0, 8.0])

    def nb():  # two drones: after split horizon, each offers the other only its own x_bar
        other = lay.other
        return NeighbourValues(x_bar[other], None, x_bar[other], rate[other],
                               np.zeros(other.size), np.zeros(other.size, bool))

    for _ in range(2000):  # 20 s at 0.01 s: the lead's integral grows, within its bound
        law.desired(x_bar, rate, nb(), 0.01)
    assert 0.0 < law.integral[0] <= 8.0 - 5.0
    assert law.integral[1] == 0.0  # the rearmost never winds up
    # the lead falls 10 m behind: now the rearmost, its signed error is negative and its
    # integral unwinds to zero (an integral of g >= 0 could never fall)
    x_bar[:] = [90.0, 100.0]
    before = law.integral[0]
    out = law.desired(x_bar, rate, nb(), 0.01)
    # the new rearmost flies at v while its integral unwinds: carried into the rear role, the
    # integral slowed the reference itself (wind_mismatch_8 with k_i 0.002: 180 m apart)
    assert out[0] == 8.0 and law.integral[0] > 0.0
    for _ in range(2000):
        law.desired(x_bar, rate, nb(), 0.01)
    assert law.integral[0] < before and law.integral[0] == 0.0


def test_a_faster_neighbours_estimate_a_few_cm_lower_does_not_become_the_reference():
    """Speed adaptation: among its neighbours' estimates a drone takes one faster than the
    slowest on offer only once it is REAR_HYSTERESIS_M lower. Three stock ArduPlanes abreast
    (-0.4 / +0.4 / 0 m/s): the middle one took whichever estimate was a few cm lower, and the
    reference it relayed flipped 0.4 m/s between the slowest drone and the next."""
    from guidance.consensus import REAR_HYSTERESIS_M, NeighbourValues, RearmostConsensus
    from guidance.graph import EdgeLayout

    v = 20.0
    lay = EdgeLayout(3, [(0, 1), (1, 2)])  # entries (owner <- other): 0<-1, 1<-2, 1<-0, 2<-1
    assert list(lay.owner) == [0, 1, 1, 2] and list(lay.other) == [1, 2, 0, 1]
    top = np.array([19.4, 20.4, 19.8])  # drone 0 the slowest, drone 1 the fastest
    x_bar = np.array([100.0, 101.0, 99.97])

    def desired(x2_m):
        law = RearmostConsensus(lay, v, floor=15.0, slope=0.06)
        x_bar[2] = x2_m
        nb = NeighbourValues(
            x_bar[lay.other], None,
            rear=np.array([100.0, x2_m, 100.0, 100.0]),  # 0 and 2 offer their own x_bar
            rear_rate=np.array([19.4, 19.8, 19.4, 19.4]),  # 0 hears its own estimate back
            rear_age=np.zeros(4), rear_echo=np.array([True, False, False, False]))
        out = law.desired(x_bar, np.full(3, 19.6), nb, 0.02, rho=top / v)
        return law, out

    law, out = desired(99.97)  # drone 2 a few cm behind drone 0, 0.4 m/s faster
    assert law.via[1] == 2 and law.rear[1] == 100.0 and law.rear_rate[1] == 19.4  # drone 0's
    # drone 1 asks the slowest drone's speed less the P term on its 1 m lead
    assert out[1] == pytest.approx((19.4 - 0.06 * 1.0) / (20.4 / v))
    law, _ = desired(100.0 - REAR_HYSTERESIS_M - 0.01)  # now well behind: it is the rear
    assert law.via[1] == 1 and law.rear_rate[1] == 19.8
    # without speed adaptation the plain minimum stands
    law = RearmostConsensus(lay, v, floor=15.0, slope=0.06)
    nb = NeighbourValues(x_bar[lay.other], None, np.array([100.0, 99.97, 100.0, 100.0]),
                         np.array([19.4, 19.8, 19.4, 19.4]), np.zeros(4),
                         np.array([True, False, False, False]))
    x_bar[2] = 99.97
    law.desired(x_bar, np.full(3, 19.6), nb, 0.02)
    assert law.via[1] == 1
