"""A lost vehicle taken back into the mission (core/readmit.py): to the short alliance, to the
final formation, to a free group, or a group of its own; and the machine flies it after."""

from __future__ import annotations

from dataclasses import replace

from gcs_alliance.core.phases import MissionPlan, MissionState, Phase, Stage, step
from gcs_alliance.core.readmit import readmit
from tests.core.phase_fixtures import (
    A_POS,
    ASSIGNED,
    B_POS,
    DONE,
    HOME,
    OBJ_A,
    OBJ_B,
    REGROUP,
    _alliance,
    _by_objective,
    _cruise,
    _plan,
    _snap,
    _state,
)


def _lose(
    plan: MissionPlan, state: MissionState, pos: dict[int, tuple[float, float]], sysid: int
) -> MissionState:
    new, _ = step(plan, state, _snap(110.0, pos, dead=(sysid,)))
    assert sysid in new.lost
    return new


def test_a_leader_lost_then_back_rejoins_its_short_alliance_as_a_follower() -> None:
    plan = _plan(replace(OBJ_A, required=3), replace(OBJ_B, required=1))
    a = _alliance(1, 0, (2, 3, 4), 3, Stage.TASK, 100.0)
    b = _alliance(2, 1, (1,), 1, Stage.TASK, 105.0)
    state = _state(a, b, objectives=(ASSIGNED, ASSIGNED), phase=Phase.TASKING)
    pos = {1: B_POS, 2: (2000.0, -100.0), 3: A_POS, 4: (2000.0, 100.0)}
    lost = _lose(plan, state, pos, 3)
    assert _by_objective(lost, 0).members == (2, 4) and _by_objective(lost, 0).leader == 2
    back, events = readmit(plan, lost, _snap(120.0, pos), 3)
    assert 3 not in back.lost
    a2 = _by_objective(back, 0)
    assert sorted(a2.members) == [2, 3, 4] and len(a2.offsets) == 3
    # the leader ICCM elected on the loss keeps leading: a switch back to 3 mid-task would
    # swap their places at the objective (ICCM's pick, 3 the middle of the line, is not taken)
    assert a2.leader == 2
    assert [e.kind for e in events] == ["alliance_repaired"]
    assert events[0].data["recruited"] == [3] and events[0].data["reason"] == "readmitted"
    assert events[0].time == 120.0
    # the machine flies it on: no loss, no shortfall, alliance B untouched
    after, d = step(plan, back, _snap(120.1, pos))
    assert [e.kind for e in d.events] == []
    assert _by_objective(after, 1).members == b.members and _by_objective(after, 1).leader == 1
    assert d.guidance.alliance[2] == d.guidance.alliance[1] >= 0  # 3 flies with 2


def test_the_nearest_short_alliance_takes_it() -> None:
    plan = _plan(replace(OBJ_A, required=3), replace(OBJ_B, required=3))
    a = _alliance(1, 0, (1, 2), 1, Stage.TRANSIT, 100.0)
    b = _alliance(2, 1, (3,), 3, Stage.TRANSIT, 100.0)
    state = _state(a, b, objectives=(ASSIGNED, ASSIGNED), phase=Phase.TASKING, lost={4})
    pos = {1: (1000.0, 0.0), 2: (1000.0, 100.0), 3: (0.0, 1000.0), 4: (100.0, 1900.0)}
    back, events = readmit(plan, state, _snap(50.0, pos), 4)
    assert events[0].data["alliance"] == 2
    assert _by_objective(back, 1).members == (3, 4)  # B is nearer to 4 than A
    assert _by_objective(back, 0) == a


def test_back_during_the_final_formation_joins_it_and_settling_starts_over() -> None:
    plan = _plan()
    final = _alliance(5, None, (1, 2, 3), 2, Stage.FINAL, 400.0)
    state = _state(
        final,
        objectives=(DONE, DONE),
        phase=Phase.FINAL,
        merged_at=400.0,
        settled_since=405.0,
        lost={4},
    )
    pos = {1: (-1000.0, -100.0), 2: (-1000.0, 0.0), 3: (-1000.0, 100.0), 4: (-1000.0, 300.0)}
    back, events = readmit(plan, state, _snap(410.0, pos), 4)
    (f,) = back.alliances
    assert f.stage is Stage.FINAL and sorted(f.members) == [1, 2, 3, 4] and len(f.offsets) == 4
    assert back.settled_since is None and back.lost == frozenset()
    assert [e.kind for e in events] == ["vehicle_readmitted"]
    assert "final formation" in events[0].message


def test_back_in_cruise_joins_the_cruise_group() -> None:
    plan = _plan()
    state = _state(_cruise((1, 2, 3), leader=2), lost={4})
    back, events = readmit(plan, state, _snap(10.0, HOME), 4)
    (c,) = back.alliances
    assert c.objective is None and sorted(c.members) == [1, 2, 3, 4]
    assert events[0].kind == "vehicle_readmitted" and events[0].data["alliance"] == 0


def test_back_while_every_alliance_is_full_makes_a_group_of_its_own_and_a_pam() -> None:
    plan = _plan(replace(OBJ_A, required=3), replace(OBJ_B, required=1))
    a = _alliance(1, 0, (1, 2, 3), 2, Stage.TRANSIT, 100.0)
    state = _state(a, objectives=(ASSIGNED, ASSIGNED), phase=Phase.TASKING, lost={4})
    pos = {1: (900.0, -100.0), 2: (900.0, 0.0), 3: (900.0, 100.0), 4: (0.0, 0.0)}
    back, events = readmit(plan, state, _snap(100.0, pos), 4)
    assert [e.kind for e in events] == ["vehicle_readmitted"]
    assert len(back.alliances) == 2
    g = back.alliances[1]
    assert (g.id, g.objective, g.members, g.leader, g.stage) == (2, None, (4,), 4, Stage.FORMATION)
    assert back.next_id == 3


def test_back_while_regrouping_joins_the_nearest_returning_group() -> None:
    plan = _plan()
    a = _alliance(1, 0, (1, 2), 1, Stage.RETURN, 100.0)
    b = _alliance(2, 1, (3,), 3, Stage.WAIT, 100.0)
    state = _state(a, b, objectives=(DONE, DONE), phase=Phase.REGROUP, lost={4})
    pos = {1: (0.0, 0.0), 2: (0.0, 100.0), 3: REGROUP, 4: (-900.0, 50.0)}
    back, _ = readmit(plan, state, _snap(200.0, pos), 4)
    assert back.alliances[1].members == (3, 4)  # nearer the regroup point's group


def test_nothing_to_do_for_a_vehicle_not_lost_dead_or_after_the_end() -> None:
    plan = _plan()
    state = _state(_cruise((1, 2, 3), leader=2), lost={4})
    assert readmit(plan, state, _snap(10.0, HOME), 3) == (state, [])  # not lost
    assert readmit(plan, state, _snap(10.0, HOME, dead=(4,)), 4) == (state, [])  # not alive
    done = replace(state, phase=Phase.DONE)
    assert readmit(plan, done, _snap(10.0, HOME), 4) == (done, [])
