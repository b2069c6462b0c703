"""Issue 11, item 8: a run that fails mid-flight writes summary.json with the reason and what
it commanded each vehicle, and says where the run directory is."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import pytest

from gcs_alliance.cli.demo import fly_on_mock
from gcs_alliance.orchestrator.options import FlightOptions
from tests.e2e.conftest import FLIGHT_TIMEOUT_S, SPEEDUP, paper

pytestmark = [pytest.mark.network, pytest.mark.slow]


class Boom(RuntimeError):
    pass


def test_a_failed_run_leaves_its_reason_and_acks(tmp_path: Path) -> None:
    out = tmp_path / "run"
    lines: list[str] = []

    def on_tick(t: float, decision: Any) -> None:
        if t >= 2.0:
            raise Boom("injected")

    async def go() -> None:
        options = FlightOptions(urls=(), out_dir=out, discover_timeout_s=20.0, climb_timeout_s=60.0)
        async with asyncio.timeout(FLIGHT_TIMEOUT_S):
            await fly_on_mock(
                paper(), out, speedup=SPEEDUP, autopilot="ardupilot", options=options,
                say=lines.append, on_tick=on_tick,
            )  # fmt: skip

    with pytest.raises(Boom):
        asyncio.run(go())
    s = json.loads((out / "summary.json").read_text())
    assert s["mission_completed"] is False
    assert s["failure"] == "failed: Boom: injected"
    assert s["aborted"]["commanded"] == {str(i): "OK" for i in range(1, 6)}
    assert "gcs" in s
    assert any(f"run directory: {out}" in line for line in lines)
    assert (
        sum(
            line.startswith("stopped: vehicle") and "commanded BRAKE, now" in line for line in lines
        )
        == 5
    )
    assert any(line.startswith("next: gcs-alliance plot") for line in lines)
