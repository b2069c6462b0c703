"""The control loop's bounded latency statistics (no network)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_alliance.orchestrator.latency import DurationHistogram
from gcs_alliance.orchestrator.options import FlightStats


def test_percentiles_within_a_bin_of_numpys() -> None:
    rng = np.random.default_rng(5)
    d = np.concatenate([rng.exponential(0.03, 20_000), rng.uniform(0.0, 0.1, 20_000)])
    h = DurationHistogram()
    for chunk in np.array_split(d, 40):  # added as ticks add them
        h.add(chunk)
    assert h.count == d.size
    for q in (1, 50, 90, 99, 99.9):
        want = float(np.percentile(d, q, method="inverted_cdf"))
        got = h.percentile(q)
        assert got is not None and abs(got - want) <= h.resolution_s, q


def test_edges_windows_and_bounded_size() -> None:
    h = DurationHistogram(resolution_s=0.001, limit_s=1.0)
    assert h.percentile(50) is None and h.counts.size == 1001
    h.add([-0.5, 0.0004, np.nan, np.inf, 0.0025, 7.0])  # NaN and inf are not counted
    assert h.count == 4
    assert h.percentile(1) == pytest.approx(0.0005)  # a negative duration is in the first bin
    assert h.percentile(75) == pytest.approx(0.0025)
    assert h.percentile(100) == 1.0  # overflow: reported as the limit
    mark = h.copy()
    h.add([0.010, 0.012])
    window = h.since(mark)
    assert window.count == 2 and window.percentile(50) == pytest.approx(0.0105)
    assert mark.count == 4  # the copy is its own
    with pytest.raises(ValueError, match="resolution"):
        DurationHistogram(resolution_s=0.0)


def test_flight_stats_summary_from_the_histogram() -> None:
    st = FlightStats(wall_start=0.0, wall_end=10.0)
    assert st.as_dict()["latency_p50_ms"] is None
    st.latency.add(np.full(99, 0.020))
    st.latency.add([0.080])
    summary = st.as_dict()
    assert summary["latency_p50_ms"] == pytest.approx(20.05)
    assert summary["latency_p99_ms"] == pytest.approx(20.05)
    st.latency.add([0.080])
    assert st.as_dict()["latency_p99_ms"] == pytest.approx(80.05)
