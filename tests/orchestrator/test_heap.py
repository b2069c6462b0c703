"""orchestrator/heap.py: the heap out of the collector's sight for a flight, handed back after;
the collections counted and timed."""

from __future__ import annotations

import gc

from gcs_alliance.orchestrator.heap import GcPauses, frozen_heap


def test_the_heap_is_frozen_for_the_block_and_handed_back() -> None:
    before = gc.get_freeze_count()
    kept = [[i] for i in range(1000)]  # containers the collector tracks
    with frozen_heap():
        assert gc.get_freeze_count() >= before + len(kept)
        assert gc.get_freeze_count() > 0
    assert gc.get_freeze_count() == 0
    with frozen_heap(enabled=False):
        assert gc.get_freeze_count() == 0
    try:
        with frozen_heap():
            raise KeyError("a flight that fails")
    except KeyError:
        pass
    assert gc.get_freeze_count() == 0


def test_a_collection_in_the_block_traverses_only_what_came_after() -> None:
    kept = [[i] for i in range(20_000)]
    with frozen_heap():
        young = [[i] for i in range(10)]
        # generation 2 holds only what was made (and survived) since the freeze
        gc.collect()
        assert len(gc.get_objects(generation=2)) < len(kept)
        assert all(any(y is o for o in gc.get_objects(generation=2)) for y in young[:1])


def test_collections_are_counted_per_generation() -> None:
    with GcPauses() as pauses:
        gc.collect(0)
        gc.collect(2)
    got = pauses.summary()
    assert got[0][0] >= 1 and got[2][0] >= 1
    assert all(ms >= 0.0 for _, ms in got.values())
    assert pauses._callback not in gc.callbacks
