"""Issue 11, item 6: preflight (fallback upload, failsafe parameters, guided, arm, take-off)
and the mission complete on a link losing 30 % of the frames each way."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from tests.e2e.conftest import SPEEDUP, fly_on_swarm, paper

pytestmark = [pytest.mark.network, pytest.mark.slow]


def test_preflight_and_mission_complete_at_30_percent_loss(tmp_path: Path) -> None:
    # The mock runs SPEEDUP times faster than real time, and ArduCopter's mission upload gives
    # up 8 s of *vehicle* time after the last item: the default 1.0 s (wall) resend is 20 s of
    # vehicle time here, too late to help. 0.2 s is the same resend every ~4 vehicle seconds
    # a real vehicle would see from the default at 1x. A round trip gets through with
    # probability 0.7 x 0.7 = 0.49, so n sends all go unanswered with probability 0.51^n:
    # 3e-4 at 12, which over the run's many requests failed one run in a busy-machine series
    # (a PARAM_SET on one vehicle); 1e-7 at 24, and the 4.8 s it allows also covers a host
    # too busy to answer in 2.4 s.
    result, _ = asyncio.run(
        fly_on_swarm(
            paper(),
            tmp_path / "run",
            setup=lambda sw: sw.faults(None).set(loss=0.3),
            command_timeout_s=4.0 / SPEEDUP,
            command_attempts=24,
        )
    )
    assert result.completed, result.summary.get("failure")
    assert result.summary["min_separation_m"] > 6.0
    commands = result.summary["gcs"]["commands"]
    # A resend of a command already acted on may be refused (preflight tolerates that);
    # nothing goes unanswered.
    assert commands["timeouts"] == 0
    assert commands["transmissions"] > commands["commands"]  # some were resent
