"""The cyclic garbage collector kept off the objects that existed before a mission."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def collector_frozen() -> Iterator[None]:
    """Keep the cyclic garbage collector off the objects that existed before the mission.

    A full collection walks every object of the process (libraries: ~250k objects, ~0.1 s),
    and a 24-drone mission allocates enough to trigger one. None of those objects is the
    mission's garbage, so they are set aside (gc.freeze) while it flies and given back after
    (gc.unfreeze); the mission's own objects are collected as usual. A process that froze
    objects itself keeps its freeze untouched (nothing is done then).
    """
    if gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
