"""The reclaim rule (fleet/reclaim.py), verdict by verdict, and the mode names the mission file
accepts kept equal to the autopilots' tables (fleet/modes.py)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from gcs_alliance.core.health import LinkHealth
from gcs_alliance.fleet.lifecycle import Reading
from gcs_alliance.fleet.modes import ARDUCOPTER_MODES, ARDUPLANE_MODES, PX4_MODES
from gcs_alliance.fleet.reclaim import Verdict, decide
from gcs_alliance.mission.model import FAILSAFE_MODES, RECLAIM_MODE_NAMES, Reclaim

CFG = Reclaim(modes=("loiter", "BRAKE"), after_s=5.0, max_times=2)
LOITER = Reading(LinkHealth.OK, ready=True, mode="LOITER", guided=False, armed=True)


def test_the_mission_file_knows_every_mode_but_its_own() -> None:
    every = set(ARDUCOPTER_MODES.values()) | set(ARDUPLANE_MODES.values())
    every |= set(PX4_MODES.values())
    assert every - {"GUIDED", "OFFBOARD", "TAKEOFF"} == RECLAIM_MODE_NAMES
    assert FAILSAFE_MODES <= RECLAIM_MODE_NAMES
    assert CFG.modes == ("LOITER", "BRAKE")  # upper-cased once, at the edge


def test_a_mode_change_is_taken_back_after_the_delay_at_most_max_times() -> None:
    d = decide(CFG, LOITER, LOITER, 4.9, 0)
    assert (d.verdict, d.reason) == (Verdict.WAIT, "out for 4.9 s of 5 s")
    d = decide(CFG, LOITER, LOITER, 5.0, 0)
    assert (d.verdict, d.reason) == (Verdict.TAKE, "from LOITER after 5.0 s out (1 of 2)")
    assert decide(CFG, LOITER, replace(LOITER, mode="BRAKE"), 7.0, 1).verdict is Verdict.TAKE
    d = decide(CFG, LOITER, LOITER, 60.0, 2)
    assert (d.verdict, d.reason) == (
        Verdict.NEVER,
        "taken back 2 time(s) already (reclaim.max_times 2)",
    )


@pytest.mark.parametrize(
    ("left", "why"),
    [
        (replace(LOITER, armed=False), "it left disarmed"),
        (replace(LOITER, landed_state=1), "it left landed"),
        (replace(LOITER, landed_state=4), "it left landing"),
        (replace(LOITER, mode="RTL", system_status=5), "it left in an autopilot failsafe (RTL)"),
        (replace(LOITER, system_status=6), "it left in an autopilot failsafe (LOITER)"),
    ],
)
def test_a_vehicle_that_left_by_landing_disarming_or_a_failsafe_is_never_taken(
    left: Reading, why: str
) -> None:
    """Even when it is now armed, in a named mode and out long enough."""
    d = decide(CFG, left, LOITER, 60.0, 0)
    assert (d.verdict, d.reason) == (Verdict.NEVER, why)


def test_one_that_landed_or_disarmed_since_it_left_is_never_taken() -> None:
    for now, why in [
        (replace(LOITER, armed=False), "it is disarmed now"),
        (replace(LOITER, landed_state=1), "it is landed now"),
        (replace(LOITER, landed_state=4), "it is landing now"),
    ]:
        d = decide(CFG, LOITER, now, 60.0, 0)
        assert (d.verdict, d.reason) == (Verdict.NEVER, why)


def test_an_unnamed_mode_or_a_failsafe_now_waits() -> None:
    rtl = replace(LOITER, mode="RTL")
    d = decide(CFG, LOITER, rtl, 60.0, 0)
    assert d.verdict is Verdict.WAIT
    assert d.reason == "it is in RTL, a failsafe mode reclaim.modes does not name (LOITER, BRAKE)"
    d = decide(CFG, LOITER, replace(LOITER, mode="STABILIZE"), 60.0, 0)
    assert d.reason == "it is in STABILIZE, a mode reclaim.modes does not name (LOITER, BRAKE)"
    d = decide(CFG, LOITER, replace(LOITER, system_status=5), 60.0, 0)
    assert (d.verdict, d.reason) == (Verdict.WAIT, "its autopilot is in a failsafe (LOITER)")
    guided = replace(LOITER, mode="GUIDED", guided=True)
    assert decide(CFG, LOITER, guided, 60.0, 0).verdict is Verdict.WAIT  # back by itself
    # a failsafe mode the mission names is taken back like any other
    allow_rtl = Reclaim(modes=("LOITER", "RTL"))
    assert decide(allow_rtl, rtl, rtl, 5.0, 0).verdict is Verdict.TAKE
