"""Acceptance of issue 2: 200 seeded random missions keep the minimum separation above D_wing
(SPEC section 9, "no collision"), with the separation guard of SPEC section 8."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from gcs_alliance.mission import parse_mission
from gcs_alliance.sim.engine import simulate
from tests.sim.random_missions import random_mission

MISSIONS = 200


def _fly(seed: int) -> tuple[int, float, bool, float]:
    mission = parse_mission(random_mission(seed))
    with tempfile.TemporaryDirectory() as out:
        s = simulate(mission, Path(out))
    return seed, s["min_separation_m"], s["mission_completed"], mission.parameters.d_wing_m


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_two_hundred_random_missions_keep_separation_above_wingspan() -> None:
    # One process: the test runner already spreads the test files over the cores.
    results = [_fly(seed) for seed in range(MISSIONS)]
    assert len(results) == MISSIONS
    too_close = [(seed, sep) for seed, sep, _, d_wing in results if not sep > d_wing]
    assert too_close == []
    # The missions are meant to be flyable: nearly all of them complete.
    completed = sum(1 for _, _, ok, _ in results if ok)
    assert completed >= 0.95 * MISSIONS


def test_random_missions_are_valid_and_seeded() -> None:
    for seed in range(50):
        a, b = random_mission(seed), random_mission(seed)
        assert a == b
        parse_mission(a)
    assert random_mission(1) != random_mission(2)
