"""The phase machine stepped one snapshot at a time (continued from test_phases.py): losses and
repair, shortfall queueing, and the guidance of each stage."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from gcs_alliance.core.navigation import Goal, GoTo, Heading, Hold, Orbit, nav_velocity
from gcs_alliance.core.phases import (
    Alliance,
    FormationSpec,
    MissionPlan,
    ObjectiveSpec,
    ObjectiveStatus,
    Phase,
    Stage,
    step,
)
from tests.core.phase_fixtures import (
    A_POS,
    ACTIVE,
    ASSIGNED,
    B_POS,
    DONE,
    HOME,
    OBJ_A,
    OBJ_B,
    PENDING,
    REGROUP,
    _alliance,
    _by_objective,
    _cruise,
    _kinds,
    _plan,
    _snap,
    _state,
)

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
