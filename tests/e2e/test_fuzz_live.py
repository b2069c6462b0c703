"""Issue 11 acceptance, fuzzed frames into a LIVE ground station over real UDP
(benchmarks/fuzz_live.py; the 1 M of the acceptance is ``python -m benchmarks.bench_fuzz
--live``): a fake vehicle sends 30,000 fuzzed frames (40 % unknown ids, each once; the rest
random-payload ATTITUDE and position messages) into a real ``gcs-alliance status`` process and
into a real ``gcs-alliance run`` flying copters_five on the mock. No crash (``status`` ends 130
on SIGINT and prints its link lines, ``run`` completes the mission), the process's RSS grows by
less than 10 MB, and every datagram sent is counted in what the ground station shows for the
link, or was dropped by the kernel for a full socket queue (/proc/net/udp ``drops``)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from benchmarks.fuzz_live import Fuzzed, fuzz_run, fuzz_status

pytestmark = [pytest.mark.network, pytest.mark.slow]

FRAMES = 30_000
RATE_HZ = 15_000.0


def _check(r: Fuzzed) -> None:
    assert r.sent == 1 + 5_000 + FRAMES  # heartbeat, warm-up, fuzzed
    assert r.accounted, (r.sent, r.kernel_drops, r.counted)
    assert r.rss_growth_mb < 10.0, r.as_dict()
    assert r.counted["rx_impostor"] == 0 and r.counted["rx_unrouted"] == 0, r.counted
    if r.kernel_drops == 0:  # every unknown id sent arrived, each counted once
        assert r.counted["rx_unknown"] == r.unknown_sent, r.counted
    else:
        assert 0 < r.counted["rx_unknown"] <= r.unknown_sent, r.counted
    # the random payloads: some positions and attitudes fail the sanity or clock check
    assert r.counted["rx_rejected"] > 0, r.counted


def test_fuzzed_frames_into_a_live_status() -> None:
    r = asyncio.run(asyncio.wait_for(fuzz_status(FRAMES, rate_hz=RATE_HZ), 240.0))
    _check(r)


def test_fuzzed_frames_into_a_live_run(tmp_path: Path) -> None:
    r, summary = asyncio.run(
        asyncio.wait_for(fuzz_run(FRAMES, tmp_path / "run", rate_hz=RATE_HZ), 280.0)
    )
    assert summary["mission_completed"], summary.get("failure")
    _check(r)
