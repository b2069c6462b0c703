"""Python's garbage collector and the control loop's tail latency.

A full (generation 2) collection traverses every container object the process holds: with the
ground station's modules loaded and 1000 vehicles, ~170,000 objects, ~60 ms of CPU
(``benchmarks/bench_ui.py``), during which the event loop runs nothing: telemetry waits, and
the setpoints that would answer it go out late. Almost all of those objects are made before
the flight (imports, the fleet, preflight) and live as long as it. :func:`frozen_heap` moves
them out of the collector's sight for the flight (``gc.freeze()``), so a collection during the
flight traverses only what the flight made since; at the end they are handed back
(``gc.unfreeze()``), and garbage among them is collected as usual afterwards. No collection is
forced at the start (it would cost a full one per flight, and a test process flies many).

:class:`GcPauses` measures the collections (``gc.callbacks``): how many per generation and how
long each held the process, for the benchmarks.
"""

from __future__ import annotations

import contextlib
import gc
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any


@contextlib.contextmanager
def frozen_heap(enabled: bool = True) -> Iterator[None]:
    """Every object tracked now out of the collector's sight until the block ends.

    Nested or concurrent blocks (two flights in one process) are harmless: the first to end
    hands everything back, and the collector then sees what it saw before."""
    if not enabled:
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


@dataclass
class GcPauses:
    """Collections while installed (``with GcPauses() as p``): per generation, their count and
    wall durations in seconds (``perf_counter`` from the collector's start to its stop)."""

    durations: dict[int, list[float]] = field(default_factory=lambda: {0: [], 1: [], 2: []})
    _start: float = 0.0

    def _callback(self, phase: str, info: dict[str, Any]) -> None:
        if phase == "start":
            self._start = time.perf_counter()
        else:
            self.durations[int(info["generation"])].append(time.perf_counter() - self._start)

    def __enter__(self) -> GcPauses:
        gc.callbacks.append(self._callback)
        return self

    def __exit__(self, *exc: object) -> None:
        gc.callbacks.remove(self._callback)

    def summary(self) -> dict[int, tuple[int, float]]:
        """Per generation: (collections, the longest in ms; 0 if none)."""
        return {g: (len(d), 1e3 * max(d, default=0.0)) for g, d in self.durations.items()}
