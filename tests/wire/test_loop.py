"""wire.loop: a fixed-rate schedule that runs a held-up tick late instead of losing it, and a
heap whose full collections skip what existed at start-up.

The schedule is judged on its pure rule (``next_tick``), driven with made-up hold-ups, so it
does not depend on how loaded the machine is.

The heap is judged by what a collection does to cycles made at each point (a weak reference
says whether one was collected), not by ``gc.get_freeze_count()``: that count also falls
whenever any frozen object is freed by reference counting, which the interpreter and the test
runner do between any two lines."""

import gc
import weakref

import pytest

from wire.loop import next_tick, settled_heap

HZ = 20.0  # a period of 50 ms


def _run(holdups_s: dict[int, float], work_s: float, seconds: float) -> list[tuple[int, float]]:
    """(tick, start time [s]) of every tick of a schedule at HZ for ``seconds``, each tick
    taking ``work_s`` plus its hold-up, if any (the loop busy elsewhere before it ran)."""
    ran, k, now = [], 0, 0.0
    while now < seconds:
        now += holdups_s.get(k, 0.0)
        ran.append((k, now))
        now += work_s
        k, delay = next_tick(k, now, HZ, work_s)
        now += delay
    return ran


class _Node:
    def __init__(self) -> None:
        self.me = self  # a reference cycle: only the cyclic collector frees it


def _unreachable_cycle() -> weakref.ref:
    """A cycle nothing else refers to, and a weak reference that dies when it is collected."""
    return weakref.ref(_Node())


def test_a_settled_heap_keeps_what_existed_out_of_full_collections_until_the_last_block_ends():
    gc.unfreeze()
    old = _Node()  # exists when the heap settles: frozen
    old_ref = weakref.ref(old)
    with settled_heap():
        assert gc.get_freeze_count() >= 1
        new = _Node()  # made after the freeze
        new_ref = weakref.ref(new)
        del old
        gc.collect()
        assert old_ref() is not None  # frozen: full collections skip it
        with settled_heap():  # nested: no second freeze
            del new
            gc.collect()
            assert new_ref() is None  # not frozen by the inner block
        gc.collect()
        assert old_ref() is not None  # the outer block still holds the freeze
    assert gc.get_freeze_count() == 0
    gc.collect()
    assert old_ref() is None  # unfrozen when the last block ends


def test_a_cycle_made_inside_a_settled_heap_is_collected():
    gc.unfreeze()
    with settled_heap():
        ref = _unreachable_cycle()
        gc.collect()
        assert ref() is None


def test_ticks_on_time_keep_to_the_period_whatever_each_one_takes():
    assert next_tick(3, 0.160, HZ, 0.010) == (4, pytest.approx(0.040))
    ran = _run({}, 0.030, 1.0)
    assert [k for k, _ in ran] == list(range(20))
    assert all(t == pytest.approx(k / HZ) for k, t in ran)


def test_a_tick_held_up_less_than_two_periods_runs_late_and_none_is_lost():
    ran = _run({5: 0.080}, 0.002, 1.0)  # tick 5 starts 80 ms late: past tick 6's due time
    assert [k for k, _ in ran] == list(range(20))
    late = dict(ran)
    # each late one half a period after the one before (its state taken before it is
    # replaced), then back on the schedule
    assert late[6] == pytest.approx(late[5] + 0.025) and late[7] == pytest.approx(late[6] + 0.025)
    assert late[8] == pytest.approx(8 / HZ)


def test_a_longer_hold_up_runs_only_the_newest_tick_due_never_a_burst():
    ran = _run({5: 0.180}, 0.002, 1.0)  # 180 ms: ticks 6, 7 and 8 come due meanwhile
    ks = [k for k, _ in ran]
    assert ks[:7] == [0, 1, 2, 3, 4, 5, 8] and ks[7:] == list(range(9, 20))
    starts = dict(ran)
    assert starts[8] == pytest.approx(starts[5] + 0.025)  # one late tick, then the schedule
    assert starts[9] == pytest.approx(starts[8] + 0.025) and starts[10] == pytest.approx(0.5)


def test_ticks_that_outlast_the_period_never_run_back_to_back():
    ran = _run({}, 0.070, 2.0)  # every tick's own work takes 1.4 periods
    assert [k for k, _ in ran][:4] == [0, 2, 4, 6]  # each the next one due after it
    assert all(t == pytest.approx(k / HZ) for k, t in ran)  # the loop free 30 ms in 100
