"""A follower held behind a no-fly zone by its slot (docs/obstacles.md, followers): watched
when far from its slot, stalled after stall_time without progress while a zone is in its
way, flies the planner's sub-goals on its own (the law treats it as a leader), and is
``escaped`` once it closes on its slot. Pure: the phase machine's follower tracking and the
decision, on hand-built snapshots; and the law of a navigating follower."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from gcs_alliance.core.control import (
    ControlGains,
    Guidance,
    accelerations,
    accelerations_reference,
)
from gcs_alliance.core.decide import decide
from gcs_alliance.core.follower_escape import track_followers
from gcs_alliance.core.mission_state import (
    Alliance,
    Event,
    FleetSnapshot,
    Index,
    MissionPlan,
    MissionState,
    ObjectiveStatus,
    Phase,
)
from gcs_alliance.core.obstacles import obstacle_field, segment_clearance
from gcs_alliance.core.phases import Stage
from tests.core.phase_fixtures import OBJ_A, _alliance, _plan, _snap

# A wall across the follower's way to its slot: north 250-300 m, east -300..300 m.
WALL = obstacle_field(
    polygons=[([(250.0, -300.0), (250.0, 300.0), (300.0, 300.0), (300.0, -300.0)], 20.0)],
    names=["wall"],
)
LEADER_AT = (1000.0, 0.0)
FOLLOWER_AT = (0.0, 0.0)  # its slot is (600, 0): 600 m away, beyond the wall
PLAN = _plan(OBJ_A, obstacles=WALL, detect_stalls=True)


def _pair(**changes: Any) -> Alliance:
    changes.setdefault("offsets", ((0.0, 0.0), (-400.0, 0.0)))
    return _alliance(1, 0, (1, 2), 1, Stage.TRANSIT, **changes)


def _track(
    a: Alliance, t: float, follower: tuple[float, float], plan: MissionPlan = PLAN
) -> tuple[Alliance, list[Event], FleetSnapshot]:
    snap = _snap(t, {1: LEADER_AT, 2: follower})
    events: list[Event] = []
    out = track_followers(plan, a, Index(snap), np.array(LEADER_AT), t, events)
    return out, events, snap


def test_a_follower_behind_a_zone_stalls_escapes_on_its_own_and_is_released() -> None:
    a, events, _ = _track(_pair(), 0.0, FOLLOWER_AT)
    assert [w.sysid for w in a.followers] == [2] and not events
    assert a.followers[0].best == 600.0
    a, events, _ = _track(a, 44.9, FOLLOWER_AT)
    assert not events and a.followers[0].stalled_at is None
    a, events, snap = _track(a, 45.0, FOLLOWER_AT)
    (stalled,) = events
    assert stalled.kind == "stalled" and stalled.data["vehicle"] == 2
    assert stalled.data["role"] == "follower" and stalled.data["obstacle"] == "wall"
    assert stalled.data["distance_m"] == 600.0 and stalled.data["stalled_since"] == 0.0
    w = a.followers[0]
    assert w.stalled_at == 0.0 and w.escape and w.escape_clearance > 0.0
    # Each leg of the escape clears the wall (the planner's clearance), the first one too.
    legs = np.array([FOLLOWER_AT, *w.escape])
    assert segment_clearance(legs[:-1], legs[1:], WALL).min() > 0.0
    # The decision: the follower navigates to its first sub-goal at cruise speed, the leader
    # stays the alliance's leader.
    state = MissionState(Phase.TASKING, 0.0, (a,), (ObjectiveStatus.ASSIGNED,), next_id=2)
    g = decide(PLAN, state, Index(snap), ()).guidance
    assert g.leader.tolist() == [0, 0] and g.is_leader.tolist() == [True, False]
    assert g.navigating.tolist() == [False, True] and g.law_leader.tolist() == [0, 1]
    to = np.asarray(w.escape[0]) - np.asarray(FOLLOWER_AT)
    np.testing.assert_allclose(g.nav_velocity[1], PLAN.cruise_speed * to / np.hypot(*to))
    # Past the wall's end, the slot in straight view: the sub-goals go, and the follower
    # follows its leader again; closing on the slot is the escape.
    beyond = (450.0, 420.0)
    a, events, _ = _track(a, 60.0, beyond)
    assert not a.followers[0].escape and not events
    a, events, _ = _track(a, 70.0, (560.0, 40.0))
    (escaped,) = events
    assert escaped.kind == "escaped" and escaped.data["vehicle"] == 2
    assert escaped.data["stalled_s"] == 70.0
    assert a.followers == ()  # back within escape_accept of its slot: no longer watched


def test_a_slot_inside_a_zone_sends_the_follower_round_it_to_its_leader() -> None:
    a = _pair(offsets=((0.0, 0.0), (-725.0, 0.0)))  # slot (275, 0): inside the wall
    a, _, _ = _track(a, 0.0, FOLLOWER_AT)
    a, events, _ = _track(a, 45.0, FOLLOWER_AT)
    assert [e.kind for e in events] == ["stalled"]
    route = a.followers[0].escape
    assert route and events[0].data["escape"] == [list(p) for p in route]
    legs = np.array([FOLLOWER_AT, *route, LEADER_AT])  # the path ends at the leader
    assert segment_clearance(legs[:-1], legs[1:], WALL).min() > 0.0


def test_with_the_escape_off_a_follower_is_reported_and_left_to_the_law() -> None:
    plan = replace(PLAN, escape=False)
    a, _, _ = _track(_pair(), 0.0, FOLLOWER_AT, plan)
    a, events, _ = _track(a, 45.0, FOLLOWER_AT, plan)
    assert [e.kind for e in events] == ["stalled"] and events[0].data["escape"] is None
    assert a.followers[0].escape == ()
    for t in (90.0, 135.0, 500.0):  # no replanning, no new events
        a, events, _ = _track(a, t, FOLLOWER_AT, plan)
        assert not events and not a.followers[0].escape


def test_far_from_its_slot_with_no_zone_in_the_way_is_not_a_stall() -> None:
    # Slot (600, 0). From (600, -700) the wall is nowhere near; from (340, -330) the straight
    # line starts 22 m off the wall's grown corner: in the repulsion's range, not blocked.
    for at in ((600.0, -700.0), (340.0, -330.0)):
        line = segment_clearance(np.array([at]), np.array([(600.0, 0.0)]), WALL)[0]
        assert line > WALL.buffer_m
        a, _, _ = _track(_pair(), 0.0, at)
        for t in (45.0, 200.0):
            a, events, _ = _track(a, t, at)
            assert not events and a.followers[0].stalled_at is None


def test_without_zones_no_follower_is_watched() -> None:
    plan = replace(PLAN, obstacles=None)
    a = _pair()
    for t in (0.0, 45.0, 100.0):
        b, events, _ = _track(a, t, FOLLOWER_AT, plan)
        assert b is a and not events


def test_a_navigating_follower_flies_the_leaders_law() -> None:
    """The law of a navigating follower is a leader's navigation term: the kernel's row equals
    that of the same vehicle named its own leader, and the other rows do not move."""
    rng = np.random.default_rng(3)
    pos = rng.uniform(-300.0, 300.0, (4, 2))
    vel = rng.uniform(-10.0, 10.0, (4, 2))
    nav = np.full((4, 2), np.nan)
    nav[0] = (12.0, 0.0)
    nav[2] = (0.0, -12.5)
    base = Guidance(
        np.zeros(4, dtype=np.intp),
        np.zeros(4, dtype=np.intp),
        rng.uniform(-200.0, 200.0, (4, 2)),
        nav,
    )
    navigating = replace(base, navigating=np.array([False, False, True, False]))
    own = replace(base, leader=np.array([0, 0, 2, 0], dtype=np.intp))
    gains = ControlGains()
    u_nav = accelerations(pos, vel, navigating, gains)
    np.testing.assert_array_equal(u_nav, accelerations(pos, vel, own, gains))
    np.testing.assert_allclose(
        accelerations_reference(pos, vel, navigating, gains), u_nav, rtol=1e-9, atol=1e-9
    )
    assert not np.allclose(u_nav[2], accelerations(pos, vel, base, gains)[2])
