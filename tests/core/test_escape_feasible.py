"""The escape plans what the vehicles can fly, and nobody is left behind a zone
(docs/obstacles.md, the escape and the regroup): no leg through a gap narrower than twice a
cruise-speed turn plus the guard's buffer, the first and the last leg included; and the final
formation is formed only when no follower is still watched far from its slot. Pure."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gcs_alliance.core.escape import escape_clearances, escape_route
from gcs_alliance.core.mission_state import FollowerWatch
from gcs_alliance.core.obstacles import clearance, obstacle_field, plan_path, segment_clearance
from gcs_alliance.core.phases import Stage, step
from tests.core.phase_fixtures import DONE, OBJ_A, REGROUP, _alliance, _plan, _snap, _state

# A wall across the way north (keep-out north 980-1120 m, east -420..120 m) and a circle to
# its east (keep-out radius 220 m about (1050, 500)): between them a gap of 160 m, which a
# vehicle at 12.5 m/s (turn radius 104 m at 1.5 m/s^2) cannot fly with a free turning circle.
FIELD = obstacle_field(
    circles=[(1050.0, 500.0, 200.0, 20.0)],
    polygons=[([(1000.0, -400.0), (1000.0, 100.0), (1100.0, 100.0), (1100.0, -400.0)], 20.0)],
    names=["circle", "wall"],
    order=[1, 0],
)
TURN = 12.5**2 / 1.5
START, GOAL = (700.0, 0.0), (1500.0, 0.0)


def _legs(route: tuple[tuple[float, float], ...]) -> np.ndarray:
    pts = np.array([START, *route, GOAL])
    return segment_clearance(pts[:-1], pts[1:], FIELD)


def test_the_grades_stop_at_a_cruise_turn_plus_the_buffer() -> None:
    plan = _plan(OBJ_A, obstacles=FIELD)
    assert escape_clearances(plan, FIELD) == (150.0, 75.0, 20.0, 10.0)  # turn unknown
    floor = TURN + 10.0
    assert escape_clearances(replace(plan, cruise_turn_radius=TURN), FIELD) == (150.0, floor)
    assert escape_clearances(replace(plan, cruise_turn_radius=300.0), FIELD) == (310.0,)


def test_the_escape_goes_round_a_gap_it_cannot_fly() -> None:
    plan = _plan(OBJ_A, obstacles=FIELD)
    lead = np.array(START)
    # Without the turn, the shortest graded path threads the gap (a leg within 80 m).
    loose = escape_route(plan, lead, GOAL)
    assert loose is not None and _legs(loose[0]).min() < 80.0 + 1e-6
    # With it every leg, the first and the last too, keeps a cruise turn plus the buffer.
    found = escape_route(replace(plan, cruise_turn_radius=TURN), lead, GOAL)
    assert found is not None
    route, kept = found
    assert kept >= TURN + 10.0
    assert _legs(route).min() >= TURN + 10.0 - 1e-3


def test_strict_ends_keep_the_first_leg_out_of_the_gap() -> None:
    # Just before the gap: the straight line runs through it (80 m from each side), outside
    # the keep-out zones, so it is the path unless the ends are held to the clearance.
    start, goal = (900.0, 200.0), (1500.0, 200.0)
    assert plan_path(start, goal, FIELD, 150.0) == (goal,)
    path = plan_path(start, goal, FIELD, 150.0, strict_ends=True)
    assert path is not None and len(path) > 1
    pts = np.array([start, *path])
    own = float(clearance(np.array([start]), FIELD)[0])  # 115 m, from the circle
    assert 80.0 < own < 150.0
    assert segment_clearance(pts[:-1], pts[1:], FIELD).min() >= min(own, 150.0) - 1e-3


def test_the_merge_waits_for_a_follower_still_behind_a_zone() -> None:
    plan = _plan(OBJ_A, obstacles=FIELD, detect_stalls=True)
    cruise = _alliance(0, None, (1, 2), 1, Stage.WAIT, 150.0)
    a = _alliance(1, 0, (3, 4), 3, Stage.WAIT, 160.0)
    a = replace(a, followers=(FollowerWatch(4, 900.0, 100.0),))
    state = _state(cruise, a, objectives=(DONE,))
    at = {1: REGROUP, 2: (REGROUP[0], REGROUP[1] + 100.0), 3: (REGROUP[0] + 50.0, 0.0)}
    # 4 is 900 m short of its slot (3's position + 100 m east): no merge yet.
    far = {**at, 4: (REGROUP[0] - 850.0, 100.0)}
    new, decision = step(plan, state, _snap(200.0, far))
    assert "regrouped" not in [e.kind for e in decision.events]
    assert [w.sysid for w in new.alliances[1].followers] == [4]
    # Back within escape_accept of its slot: the watch ends and the alliances merge.
    near = {**at, 4: (REGROUP[0] + 60.0, 160.0)}
    new, decision = step(plan, new, _snap(210.0, near))
    assert [e.kind for e in decision.events] == ["regrouped"]
    assert new.alliances[0].stage is Stage.FINAL
    # Without zones nobody is watched, and the merge is the paper's: at once; with the
    # escape off too (the paper's law with the repulsion and the guard only).
    for other in (replace(plan, obstacles=None), replace(plan, escape=False)):
        new, decision = step(other, state, _snap(200.0, far))
        assert [e.kind for e in decision.events] == ["regrouped"]
