"""Issue 11, item 6: preflight (fallback upload, failsafe parameters, guided, arm, take-off)
and the mission complete on a link losing 30 % of the frames each way."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from tests.e2e.conftest import fly_on_swarm, paper

pytestmark = [pytest.mark.network, pytest.mark.slow]


def test_preflight_and_mission_complete_at_30_percent_loss(tmp_path: Path) -> None:
    result, _ = asyncio.run(
        fly_on_swarm(paper(), tmp_path / "run", setup=lambda sw: sw.faults(None).set(loss=0.3))
    )
    assert result.completed, result.summary.get("failure")
    assert result.summary["min_separation_m"] > 6.0
    commands = result.summary["gcs"]["commands"]
    # A resend of a command already acted on may be refused (preflight tolerates that);
    # nothing goes unanswered.
    assert commands["timeouts"] == 0
    assert commands["transmissions"] > commands["commands"]  # some were resent
