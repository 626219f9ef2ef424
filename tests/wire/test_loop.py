"""wire.loop: a heap whose full collections skip what existed at start-up."""

import gc

from wire.loop import settled_heap


def test_a_settled_heap_keeps_what_existed_out_of_full_collections_until_the_last_block_ends():
    gc.unfreeze()
    before = [object() for _ in range(1000)]  # noqa: F841 (alive: frozen with the rest)
    with settled_heap():
        frozen = gc.get_freeze_count()
        assert frozen >= 1000
        garbage = []
        garbage.append(garbage)  # a cycle made inside is still collected
        del garbage
        assert gc.collect() >= 1
        with settled_heap():  # nested: one freeze, not a second collection
            assert gc.get_freeze_count() == frozen
        assert gc.get_freeze_count() == frozen  # the outer block still holds it
    assert gc.get_freeze_count() == 0

