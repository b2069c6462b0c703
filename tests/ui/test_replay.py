"""``replay`` of the paper run: what the page receives is the run's trajectories, the ones the
figures draw (issue 12, acceptance), served over loopback by the same app as the live map."""

from __future__ import annotations

import asyncio
import json
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs_alliance.record.run import read_run
from gcs_alliance.sim.engine import simulate
from gcs_alliance.ui.seat import UiOptions, replay_source, serving
from tests.e2e.conftest import paper

pytestmark = [pytest.mark.network]


def _get(url: str) -> tuple[int, Any]:
    with urllib.request.urlopen(url, timeout=30) as r:
        return r.status, json.loads(r.read())


async def test_replay_serves_the_recorded_trajectories(tmp_path: Path) -> None:
    simulate(paper(), tmp_path)
    run = read_run(tmp_path)
    options = UiOptions(port=0)
    async with serving(replay_source(run, options), options, announce=lambda _: None) as server:
        async with asyncio.timeout(60):
            status, info = await asyncio.to_thread(_get, server.url + "api/info")
            _, rec = await asyncio.to_thread(_get, server.url + "api/recording")
    assert status == 200 and info["mode"] == "replay"
    assert info["meta"]["origin"]["lat_deg"] == pytest.approx(47.397742)
    assert rec["sysids"] == [1, 2, 3, 4, 5]
    assert len(rec["time_s"]) == len(run.time)
    north = np.array(rec["north"], dtype=float).T  # (steps, n), as the figure's tracks
    east = np.array(rec["east"], dtype=float).T
    np.testing.assert_allclose(north, run.vcol("north_m"), atol=0.051)
    np.testing.assert_allclose(east, run.vcol("east_m"), atol=0.051)
    assert max(rec["alliance_count"]) == 2
    assert rec["phase"][-1] == "done"
    assert [e["kind"] for e in rec["events"]] == [e["kind"] for e in run.events]
