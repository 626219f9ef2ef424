"""One tick of the whole guidance (``guidance.formation``) against closed forms: the gains'
derived quantities, the paper law slowing the drone ahead, and an in-flight retune that keeps
the amplitude continuous."""

import math

import numpy as np
import pytest

from guidance.consensus import NeighbourValues
from guidance.formation import FormationGuidance, Gains
from guidance.graph import EdgeLayout
from guidance.pathset import LineSpec, PathSet


def test_derived_gains_period_cap_and_the_exact_laws_epsilon():
    g = Gains(v=10.0, w=0.5, amplitude_law="exact")
    assert g.period_s == pytest.approx(2 * math.pi / 0.5)
    assert g.amplitude_cap == pytest.approx(0.97 * 10.0 / 0.5)  # automatic cap
    assert Gains(v=10.0, w=0.5, a_max=8.0).amplitude_cap == 8.0
    assert 0.0 < g.epsilon < g.v and g.floor >= g.epsilon
    assert not g.adaptive and Gains(v=10.0, w=0.5, consensus_law="rearmost",
                                    speed_adapt_s=10.0).adaptive


def _pair(gains, ahead_m):
    """Two drones on parallel east lines, the first ``ahead_m`` ahead, flying at v for one
    window so x_bar is full."""
    paths = PathSet([LineSpec(0.0, 0.0, 0.0), LineSpec(0.0, 50.0, 0.0)])
    fg = FormationGuidance(paths, EdgeLayout(2, [(0, 1)]), gains, dt_hint_s=0.01)
    window_s = gains.window_periods * gains.period_s
    for k in range(int(window_s / 0.01) + 50):
        t = k * 0.01
        px = np.array([ahead_m + gains.v * t, gains.v * t])
        fg.observe(t, px, np.array([0.0, 50.0]))
        nb = NeighbourValues(fg.x_bar[fg.layout.other])  # ideal relay (paper law)
        fg.control(t, 0.01, np.full(2, gains.v), np.zeros(2), nb)
    return fg


def test_the_drone_ahead_is_slowed_and_the_one_behind_is_not():
    g = Gains(v=10.0, w=0.5, amplitude_law="exact", consensus_law="paper", slope=0.07)
    fg = _pair(g, ahead_m=10.0)
    assert fg.x_bar[0] - fg.x_bar[1] == pytest.approx(10.0, abs=0.1)
    assert fg.x_bar_dot_d[0] < g.v and fg.x_bar_dot_d[1] == pytest.approx(g.v)  # eq: dot_x_d
    assert fg.amplitude[0] > 0.0 and fg.amplitude[1] == pytest.approx(0.0, abs=1e-6)


def test_a_retune_carries_the_flight_over_and_never_jumps_the_amplitude():
    g = Gains(v=10.0, w=0.5, amplitude_law="exact", consensus_law="paper", slope=0.07)
    fg = _pair(g, ahead_m=10.0)
    new = fg.retuned(Gains(v=10.0, w=0.5, amplitude_law="exact", consensus_law="paper",
                           slope=0.03), dt_hint_s=0.01)
    assert np.array_equal(new.amplitude, fg.amplitude) and np.array_equal(new.x, fg.x)
    assert np.array_equal(new.x_bar, fg.x_bar)  # same window: the average is kept
    assert new is not fg and fg.gains.slope == 0.07  # the old one untouched
