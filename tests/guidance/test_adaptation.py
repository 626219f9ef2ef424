"""Speed factor (guidance.adaptation): achieved over model average speed, low-passed."""

import numpy as np
import pytest

from guidance.adaptation import SpeedFactor
from guidance.amplitude import average_velocity, velocity_at_amplitude


def test_the_factor_converges_to_the_achieved_over_the_model_speed():
    v, w, dt = 8.0, 0.6, 0.05
    a = np.array([0.0, 6.0, 12.0])  # three drones at fixed amplitudes
    truth = np.array([0.9, 1.1, 0.75])  # each really averages this share of the model
    f = SpeedFactor(3, v, w, tau_s=10.0, dt_hint_s=dt)
    x = np.zeros(3)
    for k in range(int(150 / dt)):
        x = x + truth * average_velocity(a, v, w) * dt
        rho = f.update((k + 1) * dt, x, a)
    assert rho == pytest.approx(truth, abs=1e-3)


def test_the_factor_is_one_until_a_period_is_seen_and_stays_in_range():
    v, w, dt = 8.0, 0.6, 0.05
    f = SpeedFactor(1, v, w, tau_s=5.0, dt_hint_s=dt)
    x = np.zeros(1)
    for k in range(int(2 * np.pi / w / dt) - 2):
        x = x + 3.0 * v * dt  # impossible: three times the top speed
        assert f.update((k + 1) * dt, x, np.zeros(1))[0] == 1.0
    for k in range(2000):
        x = x + 3.0 * v * dt
        f.update(20.0 + k * dt, x, np.zeros(1))
    assert f.rho[0] == pytest.approx(1.5)  # clipped, never more
    with pytest.raises(ValueError, match="time constant"):
        SpeedFactor(1, v, w, tau_s=0.0)


@pytest.mark.parametrize("law", ["exact", "k_a"])
def test_a_drone_flying_the_model_of_its_amplitude_law_reads_one(law):
    # rho is measured against the law that turns u / rho into an amplitude: a drone that
    # averages what its law says of each amplitude reads rho = 1, so u / rho asks u of it.
    # Against the exact average, the k_a law's drones read 0.991-0.999 here and kept a gap
    v, w, dt, k_a = 16.0, 0.6, 0.05, 1.35
    a = np.array([0.0, 6.0, 12.0, 20.0])
    said = velocity_at_amplitude(a, v, w, law, k_a)
    f = SpeedFactor(a.size, v, w, tau_s=10.0, dt_hint_s=dt, law=law, k_a=k_a)
    x = np.zeros(a.size)
    for k in range(int(150 / dt)):
        x = x + said * dt
        rho = f.update((k + 1) * dt, x, a)
    assert rho == pytest.approx(np.ones(a.size), abs=1e-9)
    if law == "k_a":  # the exact average says otherwise: the bias this removed
        assert np.all(said[1:] / average_velocity(a[1:], v, w) < 0.999)
