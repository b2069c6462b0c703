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
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from gcs_alliance.core.navigation import Goal, GoTo, Heading, Hold, Orbit, nav_velocity
from gcs_alliance.core.phases import (
    Alliance,
    Decision,
    FleetSnapshot,
    FormationSpec,
    MissionPlan,
    MissionState,
    ObjectiveSpec,
    ObjectiveStatus,
    Phase,
    Stage,
    start,
    step,
)

PENDING, ACTIVE = ObjectiveStatus.PENDING, ObjectiveStatus.ACTIVE
ASSIGNED, DONE = ObjectiveStatus.ASSIGNED, ObjectiveStatus.DONE

A_POS = (2000.0, 0.0)
B_POS = (0.0, 2000.0)
REGROUP = (-1000.0, 0.0)

OBJ_A = ObjectiveSpec(
    "A",
    A_POS,
    required=2,
    zone_radius=100.0,
    task_duration=30.0,
    detection_radius=1000.0,
    orbit_direction=-1,
)
OBJ_B = ObjectiveSpec(
    "B", B_POS, required=2, zone_radius=100.0, task_duration=30.0, activation_time=500.0
)

# The cruise line abreast, far from both objectives and from the regroup point.
HOME = {1: (0.0, -150.0), 2: (0.0, -50.0), 3: (0.0, 50.0), 4: (0.0, 150.0)}


def _plan(*objectives: ObjectiveSpec, **changes: Any) -> MissionPlan:
    plan = MissionPlan(
        sysids=(1, 2, 3, 4),
        objectives=objectives or (OBJ_A, OBJ_B),
        cruise_heading=0.0,
        cruise_formation=FormationSpec("line", 100.0),
        regroup_point=REGROUP,
        regroup_radius=200.0,
        final_formation=FormationSpec("line", 100.0),
        cruise_speed=10.0,
        v_max=20.0,
        d_commu=500.0,
        settle_time=10.0,
        formation_tolerance=2.0,
        max_final_time=100.0,
        max_time=1000.0,
        seed=7,
    )
    return replace(plan, **changes)


def _snap(
    t: float, positions: dict[int, tuple[float, float]], dead: tuple[int, ...] = ()
) -> FleetSnapshot:
    """The vehicles of ``positions`` (in sysid order), at rest; ``dead`` declared lost."""
    sysids = sorted(positions)
    return FleetSnapshot(
        time=t,
        sysids=np.array(sysids, dtype=np.int64),
        positions=np.array([positions[s] for s in sysids], dtype=float),
        velocities=np.zeros((len(sysids), 2)),
        alive=np.array([s not in dead for s in sysids], dtype=bool),
    )


def _alliance(
    aid: int,
    objective: int | None,
    members: tuple[int, ...],
    leader: int,
    stage: Stage,
    since: float = 0.0,
    **changes: Any,
) -> Alliance:
    offsets = tuple((0.0, 100.0 * i) for i in range(len(members)))
    return replace(
        Alliance(aid, objective, members, leader, offsets, stage, since, layer=aid), **changes
    )


def _cruise(
    members: tuple[int, ...] = (1, 2, 3, 4),
    leader: int = 2,
    stage: Stage = Stage.FORMATION,
    **changes: Any,
) -> Alliance:
    """The group without an objective (alliance 0)."""
    return _alliance(0, None, members, leader, stage, **changes)


def _state(
    *alliances: Alliance,
    objectives: tuple[ObjectiveStatus, ...] = (PENDING, PENDING),
    phase: Phase = Phase.CRUISE,
    **changes: Any,
) -> MissionState:
    """A mission started at t = 0 holding ``alliances``; the next alliance id follows theirs."""
    next_id = max((a.id for a in alliances), default=0) + 1
    return replace(
        MissionState(phase, 0.0, alliances, objectives, next_id=next_id, partitions=next_id - 1),
        **changes,
    )


def _kinds(decision: Decision) -> list[str]:
    return [e.kind for e in decision.events]


def _event(decision: Decision, kind: str) -> dict[str, Any]:
    """The data of the decision's one event of ``kind``."""
    (event,) = [e for e in decision.events if e.kind == kind]
    return event.data


def _by_objective(state: MissionState, k: int | None) -> Alliance:
    (a,) = [a for a in state.alliances if a.objective == k]
    return a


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


# --- losses and repair ---------------------------------------------------------------------------


def test_lost_leader_is_re_elected_and_the_shortfall_reported() -> None:
    plan = _plan(replace(OBJ_A, required=3), replace(OBJ_B, required=1))
    a = _alliance(
        1, 0, (2, 3, 4), 3, Stage.TASK, 100.0, arrivals=((2, 100.0), (3, 100.0), (4, 100.0))
    )
    b = _alliance(2, 1, (1,), 1, Stage.TASK, 105.0, arrivals=((1, 105.0),))
    state = _state(a, b, objectives=(ASSIGNED, ASSIGNED), phase=Phase.TASKING)
    pos = {1: B_POS, 2: (2000.0, -100.0), 3: A_POS, 4: (2000.0, 100.0)}
    new, decision = step(plan, state, _snap(110.0, pos, dead=(3,)))
    assert _kinds(decision) == ["vehicle_lost", "leader_elected", "alliance_short"]
    lost, elected, short = decision.events
    assert (lost.message, lost.data) == ("vehicle 3 lost", {"sysid": 3})
    # 2 and 4 are 200 m apart: a tie on W and on centrality, the lower sysid leads.
    assert elected.message == "alliance 1: leader 3 lost, new leader 2"
    assert elected.data == {
        "alliance": 1,
        "leader": 2,
        "previous": 3,
        "objective": "A",
        "reason": "leader_lost",
    }
    assert (
        short.message == "alliance 1 (A) is 1 UAV(s) short of 3 and no PAM is left; it carries on"
    )
    assert short.data == {"alliance": 1, "objective": "A", "missing": 1}
    # The survivors keep their slots; nothing else changes.
    survivors = replace(a, members=(2, 4), offsets=(a.offsets[0], a.offsets[2]), leader=2)
    assert new == replace(state, alliances=(survivors, b), lost=frozenset({3}))
    assert_array_equal(decision.guidance.alliance, [1, 0, -1, 0])
    assert_array_equal(decision.guidance.leader, [0, 1, -1, 1])


def test_lost_member_is_replaced_by_the_nearest_pam_and_iccm_re_elects() -> None:
    plan = _plan()
    cruise = _cruise((1, 2), leader=2)
    a = _alliance(1, 0, (3, 4), 3, Stage.TRANSIT, 50.0)
    state = _state(cruise, a, objectives=(ASSIGNED, PENDING), phase=Phase.TASKING)
    # 2 is nearer A than 1; 2 and 3 are 316 m apart, within d_commu.
    pos = {1: (0.0, -150.0), 2: (500.0, -100.0), 3: (800.0, 0.0), 4: (800.0, 100.0)}
    new, decision = step(plan, state, _snap(60.0, pos, dead=(4,)))
    assert _kinds(decision) == ["vehicle_lost", "leader_elected", "alliance_repaired"]
    _, elected, repaired = decision.events
    # The cruise group lost its leader to the repair.
    assert elected.data == {
        "alliance": 0,
        "leader": 1,
        "previous": 2,
        "objective": None,
        "reason": "membership",
    }
    assert repaired.message == "alliance 1 (A) recruited 2; leader 2"
    assert repaired.data == {
        "alliance": 1,
        "objective": "A",
        "recruited": [2],
        "members": [3, 2],
        "leader": 2,
    }
    rest, repaired_a = new.alliances
    assert rest == replace(cruise, members=(1,), offsets=cruise.offsets[:1], leader=1)
    # ICCM over the new members (a 2-way tie: the lower sysid), though 3 was not lost.
    assert (repaired_a.members, repaired_a.leader) == ((3, 2), 2)
    assert (repaired_a.stage, repaired_a.since) == (Stage.TRANSIT, 50.0)
    o = np.array(repaired_a.offsets)
    assert np.hypot(*(o[1] - o[0])) == pytest.approx(100.0)
    assert_allclose(o.mean(axis=0), [650.0, -50.0])
    assert new.lost == {4}


def test_short_alliance_recruits_what_is_free_and_reports_the_rest() -> None:
    plan = _plan(replace(OBJ_A, required=3), OBJ_B)
    a = _alliance(1, 0, (2, 3, 4), 3, Stage.TASK, 100.0, arrivals=((3, 100.0),))
    state = _state(_cruise((1,), leader=1), a, objectives=(ASSIGNED, PENDING), phase=Phase.TASKING)
    pos = {1: (0.0, 0.0), 2: (2000.0, -100.0), 3: A_POS, 4: (2000.0, 100.0)}
    new, decision = step(plan, state, _snap(110.0, pos, dead=(2, 4)))
    assert _kinds(decision) == [
        "vehicle_lost",
        "vehicle_lost",
        "alliance_repaired",
        "alliance_short",
    ]
    assert [e.data["sysid"] for e in decision.events[:2]] == [2, 4]
    assert decision.events[2].data["recruited"] == [1]
    assert decision.events[3].data == {"alliance": 1, "objective": "A", "missing": 1}
    # The emptied cruise group is dropped.
    (repaired,) = new.alliances
    assert (repaired.members, repaired.leader) == ((3, 1), 1)
    assert new.lost == {2, 4}
    assert decision.alliance_count == 1


def test_repair_recruits_from_a_done_alliance_when_no_pam_is_free() -> None:
    a = _alliance(1, 0, (3, 4), 3, Stage.TASK, 100.0, arrivals=((3, 100.0), (4, 100.0)))
    b = _alliance(2, 1, (1, 2), 1, Stage.RETURN, 100.0)
    state = _state(a, b, objectives=(ASSIGNED, DONE), phase=Phase.TASKING)
    pos = {1: (0.0, 1000.0), 2: (500.0, 1000.0), 3: A_POS, 4: (2000.0, 50.0)}
    new, decision = step(_plan(), state, _snap(110.0, pos, dead=(4,)))
    assert _kinds(decision) == ["vehicle_lost", "alliance_repaired"]
    assert decision.events[1].data["recruited"] == [2]
    repaired, rest = new.alliances
    assert repaired.members == (3, 2)
    assert rest == replace(b, members=(1,), offsets=b.offsets[:1])


def test_lost_member_of_a_returning_alliance_is_not_replaced() -> None:
    a = _alliance(1, 0, (3, 4), 3, Stage.RETURN, 100.0)
    cruise = _cruise((1, 2))
    state = _state(cruise, a, objectives=(DONE, PENDING), phase=Phase.REGROUP)
    pos = {**HOME, 3: (500.0, 0.0), 4: (500.0, 100.0)}
    new, decision = step(_plan(), state, _snap(110.0, pos, dead=(4,)))
    assert _kinds(decision) == ["vehicle_lost"]
    returning = replace(a, members=(3,), offsets=a.offsets[:1])
    assert new == replace(state, alliances=(cruise, returning), lost=frozenset({4}))


def test_lost_cruise_leader_is_re_elected() -> None:
    state = _state(_cruise(leader=2))
    new, decision = step(_plan(), state, _snap(10.0, HOME, dead=(2,)))
    assert _kinds(decision) == ["vehicle_lost", "leader_elected"]
    # Of 1, 3 and 4 on the east axis at -150, 50 and 150, 3 is the most central.
    assert decision.events[1].data == {
        "alliance": 0,
        "leader": 3,
        "previous": 2,
        "objective": None,
        "reason": "leader_lost",
    }
    (cruise,) = new.alliances
    assert (cruise.members, cruise.leader) == ((1, 3, 4), 3)
    assert new.lost == {2}
    assert_array_equal(decision.guidance.alliance, [0, -1, 0, 0])


def test_vehicle_missing_from_the_snapshot_is_lost() -> None:
    state = _state(_cruise(leader=2))
    snap = _snap(10.0, {s: HOME[s] for s in (1, 2, 3)})
    new, decision = step(_plan(), state, snap)
    assert _kinds(decision) == ["vehicle_lost"]
    assert decision.events[0].data == {"sysid": 4}
    (cruise,) = new.alliances
    assert (cruise.members, cruise.leader) == ((1, 2, 3), 2)
    assert new.lost == {4}
    assert_array_equal(decision.guidance.alliance, [0, 0, 0])


def test_alliance_that_loses_every_member_is_dropped() -> None:
    cruise = _cruise((1, 2))
    a = _alliance(1, 0, (3, 4), 3, Stage.TRANSIT, 50.0)
    state = _state(cruise, a, objectives=(ASSIGNED, PENDING), phase=Phase.TASKING)
    new, decision = step(_plan(), state, _snap(60.0, HOME, dead=(3, 4)))
    assert _kinds(decision)[:3] == ["vehicle_lost", "vehicle_lost", "alliance_lost"]
    assert decision.events[2].message == "alliance 1 lost all its members"
    assert decision.events[2].data == {"alliance": 1, "objective": "A"}
    assert 1 not in {b.id for b in new.alliances}
    assert new.lost == {3, 4}
    # its objective is open again and staffed from the cruise group in the same step
    # (test_objective_of_a_lost_alliance_is_served_again)
    assert new.phase is Phase.TASKING


def test_fleet_lost_entirely_leaves_no_alliance() -> None:
    # Nobody is left to detect or to fly; ending the flight is the ground station's call.
    state = _state(_cruise())
    new, decision = step(_plan(), state, _snap(10.0, HOME, dead=(1, 2, 3, 4)))
    assert _kinds(decision) == ["vehicle_lost"] * 4 + ["alliance_lost"]
    assert decision.events[4].data == {"alliance": 0, "objective": None}
    assert new == replace(state, alliances=(), lost=frozenset({1, 2, 3, 4}))
    assert decision.alliance_count == 0
    assert_array_equal(decision.guidance.alliance, [-1, -1, -1, -1])
    assert np.isnan(decision.guidance.nav_velocity).all()


def test_objective_of_a_lost_alliance_is_served_again() -> None:
    cruise = _cruise((1, 2))
    a = _alliance(1, 0, (3, 4), 3, Stage.TRANSIT, 50.0)
    state = _state(cruise, a, objectives=(ASSIGNED, PENDING), phase=Phase.TASKING)
    new, decision = step(_plan(), state, _snap(60.0, HOME, dead=(3, 4)))
    served = {a.objective for a in new.alliances}
    orphaned = [k for k, s in enumerate(new.objectives) if s is ASSIGNED and k not in served]
    assert orphaned == []
    kinds = _kinds(decision)
    assert kinds[:4] == ["vehicle_lost", "vehicle_lost", "alliance_lost", "objective_reopened"]
    # the free PAMs (1, 2) are the new alliance for objective 0, from the same step
    assert 0 in served
    assert {m for a in new.alliances if a.objective == 0 for m in a.members} == {1, 2}


# --- shortfall queueing --------------------------------------------------------------------------


def _queue_plan() -> MissionPlan:
    return _plan(replace(OBJ_A, required=3), OBJ_B)


def _queue_positions() -> dict[int, tuple[float, float]]:
    return {1: (0.0, 1500.0), 2: (2000.0, -100.0), 3: A_POS, 4: (2000.0, 100.0)}


def _a_at_task(since: float) -> Alliance:
    arrivals = ((2, since), (3, since), (4, since))
    return _alliance(1, 0, (2, 3, 4), 3, Stage.TASK, since, arrivals=arrivals)


def test_objective_needing_more_uavs_than_are_free_waits() -> None:
    state = _state(_cruise((1,), leader=1), _a_at_task(480.0), objectives=(ASSIGNED, PENDING))
    state = replace(state, phase=Phase.TASKING)
    new, decision = step(_queue_plan(), state, _snap(500.0, _queue_positions()))
    assert _kinds(decision) == ["objective_detected", "objective_waiting"]
    waiting = decision.events[1]
    assert waiting.message == "objective B needs 2 UAVs, 1 free: waiting"
    assert waiting.data == {"objective": "B", "required": 2, "available": 1}
    assert new == replace(state, objectives=(ASSIGNED, ACTIVE), waiting_reported=frozenset({1}))


def test_waiting_objective_is_reported_only_once() -> None:
    state = _state(
        _cruise((1,), leader=1),
        _a_at_task(480.0),
        objectives=(ASSIGNED, ACTIVE),
        phase=Phase.TASKING,
        waiting_reported=frozenset({1}),
    )
    new, decision = step(_queue_plan(), state, _snap(501.0, _queue_positions()))
    assert decision.events == ()
    # Equal, though a new object: the waiting set is rebuilt on every step (harmless).
    assert new == state


def test_waiting_objective_starts_the_step_after_a_task_frees_enough_uavs() -> None:
    plan = _queue_plan()
    state = _state(
        _cruise((1,), leader=1),
        _a_at_task(470.0),
        objectives=(ASSIGNED, ACTIVE),
        phase=Phase.TASKING,
        waiting_reported=frozenset({1}),
    )
    # A's task ends at 500 s: the partition ran before, with A still at work, so B waits on.
    pos = _queue_positions()
    mid, decision = step(plan, state, _snap(500.0, pos))
    assert _kinds(decision) == ["task_done"]
    assert mid.objectives == (DONE, ACTIVE)
    assert _by_objective(mid, 0).stage is Stage.RETURN
    # The next step: 1 free UAV is too few, so A's members count too; the two nearest B go.
    pos[2] = (500.0, 1500.0)
    new, decision = step(plan, mid, _snap(560.0, pos))
    assert _kinds(decision) == ["alliance_formed"]
    assert decision.events[0].data["members"] == [1, 2]
    returning, b = new.alliances
    assert (returning.id, returning.members, returning.leader) == (1, (3, 4), 3)
    assert (b.id, b.objective, b.members, b.stage, b.layer) == (2, 1, (1, 2), Stage.TRANSIT, 2)
    assert new.objectives == (DONE, ASSIGNED)
    assert new.waiting_reported == frozenset()
    assert new.partitions == mid.partitions + 1
    assert new.phase is Phase.TASKING


def test_later_objective_that_fits_is_served_while_an_earlier_one_waits() -> None:
    a = replace(OBJ_A, required=3)
    b = replace(OBJ_B, required=1, detection_radius=1000.0, activation_time=None)
    plan = _plan(a, b)
    state = _state(_cruise((1, 2), leader=1), lost=frozenset({3, 4}))
    pos = {1: (1000.0, 0.0), 2: (0.0, 1000.0), 3: HOME[3], 4: HOME[4]}
    new, decision = step(plan, state, _snap(50.0, pos, dead=(3, 4)))
    assert _kinds(decision) == [
        "objective_detected",
        "objective_detected",
        "objective_waiting",
        "alliance_formed",
    ]
    # A needs 3 of the 2 live UAVs: it waits; B needs 1 and is served, leaving 1 free.
    assert decision.events[2].data == {"objective": "A", "required": 3, "available": 1}
    assert decision.events[3].data["members"] == [2]
    cruise, b_alliance = new.alliances
    assert (cruise.members, cruise.leader) == ((1,), 1)
    assert (b_alliance.objective, b_alliance.members, b_alliance.leader) == (1, (2,), 2)
    assert new.objectives == (ACTIVE, ASSIGNED)
    assert new.waiting_reported == frozenset({0})


# --- guidance ------------------------------------------------------------------------------------


def _goal_cases() -> list[Any]:
    hold_a = replace(OBJ_A, task_kind="hold")
    orbit_a, orbit_regroup = Orbit(A_POS, 300.0, -1), Orbit(REGROUP, 100.0, 1)
    return [
        pytest.param(Stage.FORMATION, PENDING, OBJ_A, True, Heading(0.0), id="formation"),
        pytest.param(Stage.TRANSIT, ASSIGNED, OBJ_A, True, GoTo(A_POS), id="transit"),
        pytest.param(Stage.TASK, ASSIGNED, OBJ_A, True, orbit_a, id="task-orbit"),
        pytest.param(Stage.TASK, ASSIGNED, hold_a, False, Hold(A_POS), id="task-hold-multirotor"),
        pytest.param(Stage.TASK, ASSIGNED, hold_a, True, orbit_a, id="task-hold-fixed-wing"),
        pytest.param(Stage.RETURN, DONE, OBJ_A, True, GoTo(REGROUP), id="return"),
        pytest.param(Stage.WAIT, DONE, OBJ_A, True, orbit_regroup, id="wait"),
        pytest.param(Stage.FINAL, DONE, OBJ_A, True, Heading(0.5), id="final"),
    ]


@pytest.mark.parametrize(("stage", "status", "objective", "fixed_wing", "goal"), _goal_cases())
def test_leader_guidance_follows_its_stage(
    stage: Stage,
    status: ObjectiveStatus,
    objective: ObjectiveSpec,
    fixed_wing: bool,
    goal: Goal,
) -> None:
    """Each stage's leader flies its goal at cruise speed; followers get no navigation. B stays
    pending, so that a lone waiting alliance does not merge."""
    plan = _plan(
        objective,
        OBJ_B,
        fixed_wing=(fixed_wing,) * 4,
        final_formation=FormationSpec("line", 100.0, heading=0.5),
    )
    k = None if stage in (Stage.FORMATION, Stage.FINAL) else 0
    orbit = -1 if stage is Stage.TASK else 1
    a = _alliance(1, k, (1, 2), 2, stage, 100.0, orbit_direction=orbit, layer=0)
    state = _state(a, objectives=(status, PENDING), merged_at=50.0)
    # Away from everything: outside the zones, the detection radius and the regroup circle.
    pos = {1: (500.0, 500.0), 2: (500.0, 600.0)}
    _, decision = step(plan, state, _snap(110.0, pos))
    assert decision.events == ()
    g = decision.guidance
    assert_allclose(g.nav_velocity[1], nav_velocity(goal, np.array(pos[2]), 10.0))
    assert np.isnan(g.nav_velocity[0]).all()
    assert_array_equal(g.leader, [1, 1])
    assert_allclose(g.offsets, a.offsets)
