"""Bounded latency statistics: a histogram of durations with a fixed resolution.

The control loop times every setpoint it sends (1000 vehicles at 10 Hz: 10,000 durations a
second), so a run keeps counts per 0.1 ms bin instead of the durations themselves: 100,000 bins
up to 10 s (0.8 MB) whatever the length of the run, percentiles to the bin (0.1 ms), and the
counts of a window as the difference of two copies.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


class DurationHistogram:
    """Counts of durations (s) in bins of ``resolution_s`` from 0 to ``limit_s``; a negative
    duration counts in the first bin, one at or past ``limit_s`` in an overflow bin (reported
    as ``limit_s``)."""

    __slots__ = ("counts", "limit_s", "resolution_s")

    def __init__(self, resolution_s: float = 1e-4, limit_s: float = 10.0) -> None:
        if resolution_s <= 0 or limit_s <= resolution_s:
            raise ValueError("need 0 < resolution_s < limit_s")
        self.resolution_s = resolution_s
        self.limit_s = limit_s
        self.counts: npt.NDArray[np.int64] = np.zeros(round(limit_s / resolution_s) + 1, np.int64)

    def add(self, durations_s: npt.ArrayLike) -> None:
        """Count each finite duration (NaN and inf are ignored)."""
        d = np.asarray(durations_s, dtype=np.float64).ravel()
        d = d[np.isfinite(d)]
        if d.size:
            idx = np.clip((d / self.resolution_s).astype(np.int64), 0, self.counts.size - 1)
            np.add.at(self.counts, idx, 1)

    @property
    def count(self) -> int:
        return int(self.counts.sum())

    def percentile(self, q: float) -> float | None:
        """The q-th percentile (0-100, nearest rank) as its bin's middle, in s; None if empty."""
        total = self.count
        if total == 0:
            return None
        rank = max(1, int(np.ceil(q / 100.0 * total)))
        i = int(np.searchsorted(np.cumsum(self.counts), rank))
        if i == self.counts.size - 1:
            return self.limit_s
        return (i + 0.5) * self.resolution_s

    def copy(self) -> DurationHistogram:
        out = DurationHistogram(self.resolution_s, self.limit_s)
        out.counts = self.counts.copy()
        return out

    def since(self, earlier: DurationHistogram) -> DurationHistogram:
        """The durations counted after ``earlier`` (a copy of this histogram) was taken."""
        out = self.copy()
        out.counts -= earlier.counts
        return out
