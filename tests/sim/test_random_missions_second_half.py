"""Issue 2: seeds 100-199 of the 200 random missions (see test_random_missions.py)."""

from __future__ import annotations

import pytest

from tests.sim.random_missions import HALF, MISSIONS, fly_and_check


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_second_hundred_random_missions_keep_separation_above_wingspan() -> None:
    fly_and_check(range(HALF, MISSIONS))
