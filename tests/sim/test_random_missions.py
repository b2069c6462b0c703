"""Acceptance of issue 2: 200 seeded random missions keep the minimum separation above D_wing
(docs/algorithm.md §9, "no collision"), with the separation guard of docs/algorithm.md §8. This file
flies seeds 0-99; test_random_missions_second_half.py flies 100-199."""

from __future__ import annotations

import pytest

from gcs_alliance.mission import parse_mission
from tests.sim.random_missions import HALF, fly_and_check, random_mission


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
