"""The stock mapping's pieces on their own: the command delay the bank is led by."""

import math

from airborne.stock import mapping


def test_the_command_delay_settles_on_the_fix_age_plus_the_way_back_and_caps_a_stall():
    d = mapping.CommandDelay()
    for _ in range(200):  # 10 s of fixes at 20 Hz: 40 ms old on arrival, 40 ms back (4x)
        d.update(0.040, 0.040)
    assert math.isclose(d.value, 0.080, rel_tol=1e-3)
    for _ in range(20):  # a one-second stall: fixes 3 s old are led by no more than max_s
        d.update(3.0, 0.040)
    assert 0.080 < d.value < d.max_s
    for _ in range(400):
        d.update(-0.010, 0.010)  # an age the clock's estimate puts below zero counts as none
    assert math.isclose(d.value, 0.010, rel_tol=1e-3)
