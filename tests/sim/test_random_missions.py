"""Acceptance of issue 2: 200 seeded random missions keep the minimum separation above D_wing
(docs/algorithm.md §9, "no collision"), with the separation guard of docs/algorithm.md §8. This file
flies seeds 0-99; test_random_missions_second_half.py flies 100-199."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs_alliance.mission import parse_mission
from gcs_alliance.sim.engine import simulate
from tests.sim.random_missions import HALF, fly_and_check, outcome, random_mission


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_first_hundred_random_missions_keep_separation_above_wingspan() -> None:
    fly_and_check(range(0, HALF))


def test_random_missions_are_valid_and_seeded() -> None:
    for seed in range(50):
        a, b = random_mission(seed), random_mission(seed)
        assert a == b
        parse_mission(a)
    assert random_mission(1) != random_mission(2)


@pytest.mark.parametrize("max_time_s", [None, 200.0])  # completes; cut short, fails
def test_the_check_reads_what_simulate_summarises(max_time_s: float | None, tmp_path: Path) -> None:
    """fly_and_check skips simulate's recording; its two numbers are the summary's."""
    doc = random_mission(3)
    if max_time_s is not None:
        doc["max_time_s"] = max_time_s
    mission = parse_mission(doc)
    summary = simulate(mission, tmp_path)
    assert summary["mission_completed"] is (max_time_s is None)
    assert outcome(mission) == (summary["min_separation_m"], summary["mission_completed"])
