"""wire.loop: a heap whose full collections skip what existed at start-up.

Judged by what a collection does to cycles made at each point (a weak reference says whether
one was collected), not by ``gc.get_freeze_count()``: that count also falls whenever any
frozen object is freed by reference counting, which the interpreter and the test runner do
between any two lines."""

import gc
import weakref

from wire.loop import settled_heap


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
