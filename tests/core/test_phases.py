"""Transitions of the pure mission phase machine (``gcs_alliance.core.phases``).

Every test hand-builds a :class:`MissionState` and a :class:`FleetSnapshot` (a few numpy rows),
calls :func:`step` (or :func:`start`) one snapshot at a time and asserts the next state and the
events. Times and positions are chosen so that only the transition under test can fire. Plans
are built with the core's own constructors (``MissionPlan``, ``ObjectiveSpec``), the same ones
``gcs_alliance.mission.plan.mission_plan`` fills from a mission file.

Together the tests execute every statement of :func:`start` and :func:`step` (checked with
``python -m trace``) except the guard at the top of ``_merge_or_finish``, which is unreachable
from them (``step`` returns early for a finished mission).

Transition -> test:

- start: one cruise formation of the live vehicles, ICCM leader
  -> test_start_forms_one_cruise_alliance_of_the_live_vehicles
- start next to an objective: detection and partition in the first snapshot
  -> test_start_next_to_an_objective_detects_and_partitions_at_once
- nothing happens: the very same state object, no events
  -> test_step_that_changes_nothing_returns_the_same_state
- objective detected by radius (boundary inclusive, dead vehicles do not detect)
  -> test_objective_detected_at_exactly_its_detection_radius,
     test_objective_not_detected_just_outside_its_detection_radius,
     test_lost_vehicle_inside_the_detection_radius_does_not_detect
- objective activated by time (relative to the mission start; an alliance in transit is no PAM)
  -> test_objective_activated_by_time, test_objective_not_activated_before_its_time
- partition (ACPPA) and election (ICCM) on detection
  -> test_partition_forms_an_alliance_of_the_nearest_pams,
     test_partition_that_takes_the_cruise_leader_re_elects_the_cruise_group,
     test_two_objectives_detected_together_are_split_in_one_partition
- task start (leader in the zone), member arrivals, task end (duration), no arrivals
  -> test_task_starts_when_the_leader_reaches_the_zone,
     test_member_arrival_is_recorded_without_a_stage_change,
     test_task_ends_after_its_duration, test_task_goes_on_until_its_duration,
     test_task_done_without_arrivals_reports_a_nan_spread
- cruise group regroups when no objective is left open
  -> test_cruise_group_regroups_when_no_objective_is_open,
     test_cruise_group_at_the_regroup_point_regroups_and_arrives_in_one_step
- regroup arrival, merge into the final formation (and no merge while an objective is open)
  -> test_alliance_reaches_the_regroup_point,
     test_last_arrival_at_the_regroup_point_merges_into_the_final_formation,
     test_no_merge_while_an_objective_is_pending
- final formation settle: timer starts, holds at the tolerance, completes, is interrupted,
  never settles
  -> test_settle_timer_starts_when_the_final_formation_is_within_tolerance,
     test_settle_timer_keeps_running_at_exactly_the_tolerance,
     test_final_formation_held_for_the_settle_time_completes_the_mission,
     test_settle_interrupted_when_the_formation_error_exceeds_the_tolerance,
     test_final_formation_that_never_settles_fails
- mission timeout; finished missions ignore snapshots
  -> test_mission_times_out_after_max_time, test_finished_mission_ignores_further_snapshots
- losses: leader lost (ICCM re-election) with the shortfall reported, member lost (repair from
  the nearest PAM, ICCM over the new members), partial repair, repair from a done alliance,
  no repair outside transit/task, cruise leader lost, vehicle missing from the snapshot,
  alliance lost entirely, whole fleet lost
  -> test_lost_leader_is_re_elected_and_the_shortfall_reported,
     test_lost_member_is_replaced_by_the_nearest_pam_and_iccm_re_elects,
     test_short_alliance_recruits_what_is_free_and_reports_the_rest,
     test_repair_recruits_from_a_done_alliance_when_no_pam_is_free,
     test_lost_member_of_a_returning_alliance_is_not_replaced,
     test_lost_cruise_leader_is_re_elected,
     test_vehicle_missing_from_the_snapshot_is_lost,
     test_alliance_that_loses_every_member_is_dropped,
     test_fleet_lost_entirely_leaves_no_alliance,
     test_objective_of_a_lost_alliance_is_served_again
- shortfall queueing: an objective waits (reported once), starts when enough UAVs are free,
  a later objective that fits goes first
  -> test_objective_needing_more_uavs_than_are_free_waits,
     test_waiting_objective_is_reported_only_once,
     test_waiting_objective_starts_the_step_after_a_task_frees_enough_uavs,
     test_later_objective_that_fits_is_served_while_an_earlier_one_waits
- guidance of each stage's leader
  -> test_leader_guidance_follows_its_stage
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from gcs_alliance.core.navigation import Orbit, nav_velocity
from gcs_alliance.core.phases import (
    Alliance,
    MissionState,
    Phase,
    Stage,
    start,
    step,
)
from tests.core.phase_fixtures import (
    A_POS,
    ASSIGNED,
    DONE,
    HOME,
    OBJ_A,
    OBJ_B,
    PENDING,
    REGROUP,
    _alliance,
    _by_objective,
    _cruise,
    _event,
    _kinds,
    _plan,
    _snap,
    _state,
)

# --- start and the no-op step --------------------------------------------------------------------


def test_start_forms_one_cruise_alliance_of_the_live_vehicles() -> None:
    plan = _plan()
    state, decision = start(plan, _snap(0.0, HOME, dead=(4,)))
    (cruise,) = state.alliances
    # A line of three: the middle one is the most central (all tie on W), so it leads.
    assert (cruise.id, cruise.objective, cruise.members, cruise.leader) == (0, None, (1, 2, 3), 2)
    assert (cruise.stage, cruise.since, cruise.layer) == (Stage.FORMATION, 0.0, 0)
    assert_allclose(cruise.offsets, [HOME[1], HOME[2], HOME[3]], atol=1e-9)
    assert state.phase is Phase.CRUISE
    assert state.objectives == (PENDING, PENDING)
    assert (state.started_at, state.next_id, state.partitions) == (0.0, 1, 0)
    assert state.lost == frozenset()
    assert _kinds(decision) == ["mission_started"]
    assert _event(decision, "mission_started") == {"members": [1, 2, 3], "leader": 2}
    g = decision.guidance
    assert_array_equal(g.alliance, [0, 0, 0, -1])
    assert_array_equal(g.leader, [1, 1, 1, -1])
    assert_allclose(g.nav_velocity[1], [10.0, 0.0])  # the cruise heading, north
    assert np.isnan(g.nav_velocity[[0, 2, 3]]).all()
    assert (decision.alliance_count, decision.alliance_ids) == (1, (0,))


def test_start_next_to_an_objective_detects_and_partitions_at_once() -> None:
    snap = _snap(0.0, {**HOME, 3: (1000.0, 0.0), 4: (1000.0, 100.0)})
    state, decision = start(_plan(), snap)
    assert _kinds(decision) == ["mission_started", "objective_detected", "alliance_formed"]
    assert state.objectives == (ASSIGNED, PENDING)
    assert _by_objective(state, 0).members == (3, 4)
    assert _by_objective(state, None).members == (1, 2)
    assert state.phase is Phase.TASKING


def test_step_that_changes_nothing_returns_the_same_state() -> None:
    state = _state(_cruise())
    new, decision = step(_plan(), state, _snap(10.0, HOME))
    assert new is state
    assert decision.events == ()
    assert decision.phase is Phase.CRUISE
    assert not decision.finished


# --- objective detection -------------------------------------------------------------------------


def test_objective_detected_at_exactly_its_detection_radius() -> None:
    # 3 is exactly 1000 m (the detection radius) from A; 4 is 1104 m away.
    snap = _snap(50.0, {**HOME, 3: (1000.0, 0.0), 4: (900.0, 100.0)})
    new, decision = step(_plan(), _state(_cruise()), snap)
    assert _kinds(decision) == ["objective_detected", "alliance_formed"]
    detected = next(e for e in decision.events if e.kind == "objective_detected")
    assert detected.message == "objective A detected by vehicle 3"
    assert detected.data == {"objective": "A", "recruiter": 3, "required": 2}
    assert detected.time == 50.0
    assert new.objectives == (ASSIGNED, PENDING)


def test_objective_not_detected_just_outside_its_detection_radius() -> None:
    state = _state(_cruise())
    snap = _snap(50.0, {**HOME, 3: (999.999, 0.0), 4: (900.0, 100.0)})
    new, decision = step(_plan(), state, snap)
    assert new is state
    assert decision.events == ()


def test_lost_vehicle_inside_the_detection_radius_does_not_detect() -> None:
    # 3 was lost earlier and has drifted onto A: a lost vehicle's position is not trusted.
    state = _state(_cruise((1, 2, 4)), lost=frozenset({3}))
    snap = _snap(50.0, {**HOME, 3: (2000.0, 0.0)}, dead=(3,))
    new, decision = step(_plan(), state, snap)
    assert new is state
    assert decision.events == ()


def test_objective_activated_by_time() -> None:
    # B activates 500 s after the mission's start, whoever is near; A's alliance, still in
    # transit, is no PAM and is left as it is.
    a = _alliance(1, 0, (3, 4), 3, Stage.TRANSIT, since=590.0)
    state = _state(
        _cruise((1, 2)),
        a,
        objectives=(ASSIGNED, PENDING),
        phase=Phase.TASKING,
        started_at=100.0,
    )
    new, decision = step(_plan(), state, _snap(600.0, HOME))
    assert _kinds(decision) == ["objective_detected", "alliance_formed"]
    detected = decision.events[0]
    assert detected.message == "objective B activated by time"
    assert detected.data == {"objective": "B", "recruiter": None, "required": 2}
    assert new.objectives == (ASSIGNED, ASSIGNED)
    untouched, b = new.alliances  # the emptied cruise group is dropped
    assert untouched is a
    assert (b.id, b.objective, b.members, b.layer) == (2, 1, (1, 2), 2)


def test_objective_not_activated_before_its_time() -> None:
    state = _state(_cruise(), started_at=100.0)
    new, decision = step(_plan(), state, _snap(599.9, HOME))
    assert new is state
    assert decision.events == ()


# --- partition -----------------------------------------------------------------------------------


def test_partition_forms_an_alliance_of_the_nearest_pams() -> None:
    plan = _plan()
    cruise = _cruise()
    pos = {**HOME, 3: (1000.0, 0.0), 4: (900.0, 100.0)}
    new, decision = step(plan, _state(cruise), _snap(50.0, pos))
    assert new.phase is Phase.TASKING
    assert (new.next_id, new.partitions) == (2, 1)
    rest, a = new.alliances
    # The cruise group keeps its other members, their slots and its leader.
    assert rest == replace(cruise, members=(1, 2), offsets=cruise.offsets[:2])
    assert (a.id, a.objective, a.members, a.leader) == (1, 0, (3, 4), 3)  # 2-way tie: lower sysid
    assert (a.stage, a.since, a.layer, a.arrivals) == (Stage.TRANSIT, 50.0, 1, ())
    # A line abreast across the course to A, about the members' centroid, 100 m apart.
    o = np.array(a.offsets)
    assert_allclose(o.mean(axis=0), [950.0, 50.0])
    gap = o[1] - o[0]
    to_a = np.asarray(A_POS) - o.mean(axis=0)
    assert np.hypot(*gap) == pytest.approx(100.0)
    assert float(gap @ to_a) == pytest.approx(0.0, abs=1e-6)
    formed = _event(decision, "alliance_formed")
    assert formed["alliance"] == 1 and formed["objective"] == "A"
    assert formed["members"] == [3, 4] and formed["leader"] == 3
    assert formed["eta_s"] == pytest.approx(math.hypot(1100.0, 100.0) / plan.v_max)
    assert formed["makespan_s"] == pytest.approx(formed["eta_s"])
    g = decision.guidance
    assert_array_equal(g.alliance, [0, 0, 1, 1])
    assert_array_equal(g.leader, [1, 1, 2, 2])
    assert_allclose(g.nav_velocity[2], [10.0, 0.0])  # straight at A
    assert decision.alliance_ids == (0, 1)


def test_partition_that_takes_the_cruise_leader_re_elects_the_cruise_group() -> None:
    pos = {**HOME, 3: (1000.0, 0.0), 4: (900.0, 100.0)}
    new, decision = step(_plan(), _state(_cruise(leader=3)), _snap(50.0, pos))
    assert _kinds(decision) == ["objective_detected", "leader_elected", "alliance_formed"]
    elected = next(e for e in decision.events if e.kind == "leader_elected")
    assert elected.message == "alliance 0: new leader 1"
    assert elected.data == {
        "alliance": 0,
        "leader": 1,
        "previous": 3,
        "objective": None,
        "reason": "membership",
    }
    assert _by_objective(new, None).leader == 1


def test_two_objectives_detected_together_are_split_in_one_partition() -> None:
    b = replace(OBJ_B, detection_radius=1000.0, activation_time=None)
    plan = _plan(OBJ_A, b, altitude_step=10.0)
    pos = {1: (0.0, 1000.0), 2: (100.0, 900.0), 3: (1000.0, 0.0), 4: (900.0, 100.0)}
    new, decision = step(plan, _state(_cruise()), _snap(50.0, pos))
    assert _kinds(decision) == [
        "objective_detected",
        "objective_detected",
        "alliance_formed",
        "alliance_formed",
    ]
    assert [e.data["objective"] for e in decision.events] == ["A", "B", "A", "B"]
    # The cruise group is emptied and dropped; one partition (one ACPPA run) for both.
    a, b_alliance = new.alliances
    assert (a.id, a.objective, a.members, a.leader, a.layer) == (1, 0, (3, 4), 3, 1)
    assert (b_alliance.id, b_alliance.objective, b_alliance.members) == (2, 1, (1, 2))
    assert (b_alliance.leader, b_alliance.layer) == (1, 2)
    assert (new.next_id, new.partitions, new.objectives) == (3, 1, (ASSIGNED, ASSIGNED))
    makespans = {e.data["makespan_s"] for e in decision.events if e.kind == "alliance_formed"}
    assert len(makespans) == 1
    # Each alliance flies at its own layer.
    assert_allclose(decision.guidance.altitude_m, [120.0, 120.0, 110.0, 110.0])
    assert decision.alliance_count == 2


# --- task ----------------------------------------------------------------------------------------


def _task_state(a: Alliance) -> MissionState:
    return _state(_cruise((1, 2)), a, objectives=(ASSIGNED, PENDING), phase=Phase.TASKING)


def test_task_starts_when_the_leader_reaches_the_zone() -> None:
    plan = _plan()
    a = _alliance(1, 0, (3, 4), 3, Stage.TRANSIT, since=50.0)
    state = _task_state(a)
    # The leader exactly on the zone's edge (100 m), the member still outside.
    snap = _snap(100.0, {**HOME, 3: (1900.0, 0.0), 4: (1800.0, 100.0)})
    new, decision = step(plan, state, snap)
    assert _kinds(decision) == ["task_started"]
    assert decision.events[0].message == "alliance 1 at A: task started"
    assert decision.events[0].data == {"alliance": 1, "objective": "A"}
    # The orbit direction is the objective's (-1), not the alliance's default.
    expected = replace(a, stage=Stage.TASK, since=100.0, orbit_direction=-1, arrivals=((3, 100.0),))
    assert new.alliances == (state.alliances[0], expected)
    assert new.phase is Phase.TASKING
    assert new.objectives == (ASSIGNED, PENDING)
    want = nav_velocity(Orbit(A_POS, OBJ_A.orbit_radius, -1), np.array([1900.0, 0.0]), 10.0)
    assert_allclose(decision.guidance.nav_velocity[2], want)


def test_member_arrival_is_recorded_without_a_stage_change() -> None:
    a = _alliance(1, 0, (3, 4), 3, Stage.TRANSIT, since=50.0)
    state = _task_state(a)
    snap = _snap(100.0, {**HOME, 3: (1800.0, 0.0), 4: (2000.0, 50.0)})
    new, decision = step(_plan(), state, snap)
    assert decision.events == ()
    assert new == replace(state, alliances=(state.alliances[0], replace(a, arrivals=((4, 100.0),))))


def _in_zone_a() -> dict[int, tuple[float, float]]:
    return {1: (0.0, 2000.0), 2: (0.0, 2050.0), 3: (2000.0, 0.0), 4: (2000.0, 50.0)}


def test_task_ends_after_its_duration() -> None:
    a = _alliance(1, 0, (3, 4), 3, Stage.TASK, 100.0, arrivals=((3, 100.0), (4, 104.0)))
    b = _alliance(2, 1, (1, 2), 1, Stage.TASK, 110.0, arrivals=((1, 110.0), (2, 110.0)))
    state = _state(a, b, objectives=(ASSIGNED, ASSIGNED), phase=Phase.TASKING)
    new, decision = step(_plan(), state, _snap(130.0, _in_zone_a()))
    assert _kinds(decision) == ["task_done"]
    assert decision.events[0].message == "alliance 1 done at A; regrouping"
    assert decision.events[0].data == {
        "alliance": 1,
        "objective": "A",
        "members": [3, 4],
        "leader": 3,
        "arrival_spread_s": 4.0,
        "arrivals": {"3": 100.0, "4": 104.0},
    }
    assert new.alliances == (replace(a, stage=Stage.RETURN, since=130.0), b)
    assert new.objectives == (DONE, ASSIGNED)
    assert new.phase is Phase.TASKING  # B is still at its task
    assert_allclose(decision.guidance.nav_velocity[2], [-10.0, 0.0])  # to the regroup point


def test_task_goes_on_until_its_duration() -> None:
    a = _alliance(1, 0, (3, 4), 3, Stage.TASK, 100.0, arrivals=((3, 100.0), (4, 104.0)))
    b = _alliance(2, 1, (1, 2), 1, Stage.TASK, 110.0, arrivals=((1, 110.0), (2, 110.0)))
    state = _state(a, b, objectives=(ASSIGNED, ASSIGNED), phase=Phase.TASKING)
    new, decision = step(_plan(), state, _snap(129.9, _in_zone_a()))
    assert new is state
    assert decision.events == ()


def test_task_done_without_arrivals_reports_a_nan_spread() -> None:
    # Both members on the 300 m orbit, outside the 100 m zone, never entered it.
    a = _alliance(1, 0, (3, 4), 3, Stage.TASK, 100.0)
    state = _task_state(a)
    snap = _snap(130.0, {**HOME, 3: (2300.0, 0.0), 4: (2000.0, 300.0)})
    new, decision = step(_plan(), state, snap)
    done = _event(decision, "task_done")
    assert math.isnan(done["arrival_spread_s"])
    assert done["arrivals"] == {}
    assert _by_objective(new, 0).stage is Stage.RETURN


# --- regroup and merge ---------------------------------------------------------------------------


def test_cruise_group_regroups_when_no_objective_is_open() -> None:
    plan = _plan(OBJ_A)
    a = _alliance(1, 0, (3, 4), 3, Stage.TASK, 100.0, arrivals=((3, 100.0), (4, 100.0)))
    state = _state(_cruise((1, 2)), a, objectives=(ASSIGNED,), phase=Phase.TASKING)
    new, decision = step(plan, state, _snap(110.0, _in_zone_a() | {1: HOME[1], 2: HOME[2]}))
    assert _kinds(decision) == ["regroup"]
    assert decision.events[0].message == "alliance 0: no objective left for it; regrouping"
    assert decision.events[0].data == {"alliance": 0}
    assert new.alliances == (replace(state.alliances[0], stage=Stage.RETURN, since=110.0), a)
    assert new.phase is Phase.TASKING


def test_cruise_group_at_the_regroup_point_regroups_and_arrives_in_one_step() -> None:
    plan = _plan(OBJ_A)
    a = _alliance(1, 0, (3, 4), 3, Stage.RETURN, 100.0)
    state = _state(_cruise((1, 2)), a, objectives=(DONE,), phase=Phase.REGROUP)
    pos = {1: (-1000.0, 0.0), 2: (-1000.0, 100.0), 3: (500.0, 0.0), 4: (500.0, 100.0)}
    new, decision = step(plan, state, _snap(110.0, pos))
    assert _kinds(decision) == ["regroup", "at_regroup"]
    assert new.alliances[0].stage is Stage.WAIT
    assert new.alliances[0].since == 110.0
    assert new.phase is Phase.REGROUP


def test_alliance_reaches_the_regroup_point() -> None:
    plan = _plan(OBJ_A)
    cruise = _cruise((1, 2), stage=Stage.RETURN)
    a = _alliance(1, 0, (3, 4), 3, Stage.RETURN, 130.0, orbit_direction=-1)
    state = _state(cruise, a, objectives=(DONE,), phase=Phase.REGROUP)
    # A's leader exactly on the regroup circle (200 m); the cruise group still on its way.
    pos = {**HOME, 3: (-800.0, 0.0), 4: (-700.0, 0.0)}
    new, decision = step(plan, state, _snap(200.0, pos))
    assert _kinds(decision) == ["at_regroup"]
    assert decision.events[0].message == "alliance 1 at the regroup point"
    assert decision.events[0].data == {"alliance": 1}
    assert new.alliances == (cruise, replace(a, stage=Stage.WAIT, since=200.0, orbit_direction=1))
    assert new.phase is Phase.REGROUP
    assert new.merged_at is None


def test_last_arrival_at_the_regroup_point_merges_into_the_final_formation() -> None:
    plan = _plan(OBJ_A)
    cruise = _cruise((1, 2), leader=1, stage=Stage.WAIT, since=150.0)
    a = _alliance(1, 0, (3, 4), 3, Stage.RETURN, 130.0)
    state = _state(cruise, a, objectives=(DONE,), phase=Phase.REGROUP)
    # 3 sits on the regroup point, the others 100 m around it: 3 is the most central.
    pos = {1: (-1100.0, 0.0), 2: (-1000.0, 100.0), 3: (-1000.0, 0.0), 4: (-900.0, 0.0)}
    new, decision = step(plan, state, _snap(200.0, pos))
    assert _kinds(decision) == ["at_regroup", "regrouped"]
    regrouped = decision.events[1]
    assert regrouped.message == "2 alliance(s) regrouped into one: 4 UAVs in line, leader 3"
    assert regrouped.data == {
        "alliance": 2,
        "members": [1, 2, 3, 4],
        "leader": 3,
        "shape": "line",
    }
    (final,) = new.alliances
    assert (final.id, final.objective, final.members, final.leader) == (2, None, (1, 2, 3, 4), 3)
    assert (final.stage, final.since, final.layer) == (Stage.FINAL, 200.0, 0)
    # The final line abreast (heading north: along east), 100 m apart, about the centroid.
    o = np.array(final.offsets)
    assert_allclose(o[:, 0], -1000.0)
    assert_allclose(np.sort(o[:, 1]), [-125.0, -25.0, 75.0, 175.0])
    assert (new.phase, new.merged_at, new.settled_since, new.next_id) == (
        Phase.FINAL,
        200.0,
        None,
        3,
    )
    assert decision.alliance_ids == (2,)


def test_no_merge_while_an_objective_is_pending() -> None:
    plan = _plan(replace(OBJ_A, required=4), OBJ_B)
    a = _alliance(1, 0, (1, 2, 3, 4), 3, Stage.WAIT, 150.0)
    state = _state(a, objectives=(DONE, PENDING), phase=Phase.REGROUP)
    pos = {1: (-1100.0, 0.0), 2: (-1000.0, 100.0), 3: (-1000.0, 0.0), 4: (-900.0, 0.0)}
    new, decision = step(plan, state, _snap(300.0, pos))
    assert new is state
    assert decision.events == ()


# --- final formation -----------------------------------------------------------------------------

FINAL_OFFSETS = ((0.0, -150.0), (0.0, -50.0), (0.0, 50.0), (0.0, 150.0))


def _final_state(settled_since: float | None) -> MissionState:
    final = Alliance(2, None, (1, 2, 3, 4), 2, FINAL_OFFSETS, Stage.FINAL, 600.0)
    return _state(
        final,
        objectives=(DONE,),
        phase=Phase.FINAL,
        merged_at=600.0,
        settled_since=settled_since,
    )


def _in_final_formation(shift_of_4: float = 0.0) -> dict[int, tuple[float, float]]:
    """The final slots moved to the regroup point, vehicle 4 ``shift_of_4`` m north of its slot.

    With one of four members off by d, the mean pair formation error is 2 d / 4 = d / 2."""
    slots = zip((1, 2, 3, 4), FINAL_OFFSETS, strict=True)
    pos = {s: (o[0] + REGROUP[0], o[1] + REGROUP[1]) for s, o in slots}
    pos[4] = (pos[4][0] + shift_of_4, pos[4][1])
    return pos


def test_settle_timer_starts_when_the_final_formation_is_within_tolerance() -> None:
    state = _final_state(None)
    new, decision = step(_plan(OBJ_A), state, _snap(605.0, _in_final_formation()))
    assert decision.events == ()
    assert new == replace(state, settled_since=605.0)
    assert new.phase is Phase.FINAL


def test_settle_timer_keeps_running_at_exactly_the_tolerance() -> None:
    state = _final_state(600.0)
    new, decision = step(_plan(OBJ_A), state, _snap(605.0, _in_final_formation(4.0)))  # 2.0 m
    assert new is state
    assert decision.events == ()


def test_final_formation_held_for_the_settle_time_completes_the_mission() -> None:
    state = _final_state(600.0)
    new, decision = step(_plan(OBJ_A), state, _snap(610.0, _in_final_formation()))
    assert _kinds(decision) == ["mission_done"]
    assert decision.events[0].message == (
        "final formation held within 2 m for 10 s: mission complete"
    )
    assert decision.events[0].data == {"formation_error_m": pytest.approx(0.0, abs=1e-9)}
    assert new == replace(state, phase=Phase.DONE, finished_at=610.0)
    assert decision.phase is Phase.DONE and decision.finished


def test_settle_interrupted_when_the_formation_error_exceeds_the_tolerance() -> None:
    state = _final_state(600.0)
    new, decision = step(_plan(OBJ_A), state, _snap(608.0, _in_final_formation(10.0)))  # 5 m
    assert decision.events == ()
    assert new == replace(state, settled_since=None)
    assert new.phase is Phase.FINAL


def test_final_formation_that_never_settles_fails() -> None:
    state = _final_state(None)
    new, decision = step(_plan(OBJ_A), state, _snap(700.5, _in_final_formation(10.0)))
    assert _kinds(decision) == ["mission_failed"]
    failed = decision.events[0]
    assert failed.message == "final formation did not settle within 100 s (error 5.0 m)"
    assert failed.data == {"reason": "not_settled", "formation_error_m": pytest.approx(5.0)}
    assert new == replace(state, phase=Phase.FAILED, finished_at=700.5)
    assert decision.finished


# --- timeout and the end -------------------------------------------------------------------------


@pytest.mark.parametrize(("t", "fails"), [(1000.0, False), (1000.5, True)])
def test_mission_times_out_after_max_time(t: float, fails: bool) -> None:
    state = _state(_cruise(), objectives=(PENDING,))
    new, decision = step(_plan(OBJ_A), state, _snap(t, HOME))
    if not fails:
        assert new is state
        assert decision.events == ()
        return
    assert _kinds(decision) == ["mission_failed"]
    assert decision.events[0].message == "mission timed out after 1000 s"
    assert decision.events[0].data == {"reason": "timeout"}
    assert new == replace(state, phase=Phase.FAILED, finished_at=1000.5)
    assert decision.finished


@pytest.mark.parametrize("phase", [Phase.DONE, Phase.FAILED])
def test_finished_mission_ignores_further_snapshots(phase: Phase) -> None:
    state = replace(_final_state(600.0), phase=phase, finished_at=610.0)
    # A lost vehicle and a broken formation: nothing is looked at any more.
    snap = _snap(620.0, _in_final_formation(50.0), dead=(4,))
    new, decision = step(_plan(OBJ_A), state, snap)
    assert new is state
    assert decision.events == ()
    assert decision.phase is phase and decision.finished
