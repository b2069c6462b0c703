"""A vehicle that comes back into the mission (issue 11, item 1; docs/algorithm.md §5): the
inverse of a loss, pure like the rest of the phase machine.

The phase machine takes a vehicle out when it stops being alive in the snapshot (it joins
``state.lost``; its alliance is repaired, and re-elects by ICCM if it led). :func:`readmit`
puts a lost vehicle back, by the rule the machine staffs alliances with (docs/algorithm.md §5:
a short alliance recruits the nearest PAMs):

1. an alliance short of its objective's requirement (transit or task) takes it: of several,
   the one whose objective is nearest to the vehicle; the alliance's formation is laid again
   about its members, its leader kept (ICCM elects only an alliance whose leader is gone),
   event ``alliance_repaired``;
2. else the final formation, laid again (its settling starts over), event ``vehicle_readmitted``;
3. else the nearest group without an objective (the cruise group), or regrouping (return or
   wait), laid again; else a new cruise group of its own, a PAM for the next partition.
"""

from __future__ import annotations

from dataclasses import replace

from gcs_alliance.core.mission_state import (
    Alliance,
    Event,
    FleetSnapshot,
    FormationSpec,
    Index,
    MissionPlan,
    MissionState,
    ObjectiveSpec,
    Phase,
    Stage,
    dist,
    event,
    form,
    heading_to,
)


def readmit(
    plan: MissionPlan, state: MissionState, snap: FleetSnapshot, sysid: int
) -> tuple[MissionState, list[Event]]:
    """``state`` with ``sysid`` (lost, alive in ``snap``) back in an alliance, and the events.
    A vehicle that is not lost, not alive, or a mission that is over: ``state`` unchanged."""
    idx = Index(snap)
    row = idx.row.get(sysid)
    if (
        sysid not in state.lost
        or row is None
        or not bool(snap.alive[row])
        or state.phase in (Phase.DONE, Phase.FAILED)
    ):
        return state, []
    t = snap.time
    here = snap.positions[row]
    state = replace(state, lost=state.lost - {sysid})
    alliances = list(state.alliances)
    short = [
        n
        for n, a in enumerate(alliances)
        if a.objective is not None
        and a.stage in (Stage.TRANSIT, Stage.TASK)
        and len(a.members) < plan.objectives[a.objective].required
    ]
    if short:
        n = min(short, key=lambda n: dist(here, _objective(plan, alliances[n]).position))
        a = alliances[n]
        obj = _objective(plan, a)
        b = _join(plan, idx, a, sysid, obj.formation, heading_to(idx, a.members, obj.position))
        alliances[n] = b
        return replace(state, alliances=tuple(alliances)), [
            event(
                t,
                "alliance_repaired",
                f"alliance {a.id} ({obj.name}) took back {sysid}; leader {b.leader}",
                alliance=a.id,
                objective=obj.name,
                recruited=[sysid],
                members=list(b.members),
                leader=b.leader,
                reason="readmitted",
            )
        ]
    final = [n for n, a in enumerate(alliances) if a.stage is Stage.FINAL]
    if final:
        n = final[0]
        b = _join(plan, idx, alliances[n], sysid, plan.final_formation, None)
        alliances[n] = b
        state = replace(state, alliances=tuple(alliances), settled_since=None)
        return state, [_readmitted(t, sysid, b, "the final formation")]
    free = [
        n
        for n, a in enumerate(alliances)
        if a.objective is None or a.stage in (Stage.RETURN, Stage.WAIT)
    ]
    if free:
        n = min(free, key=lambda n: dist(here, idx.pos([alliances[n].leader])[0]))
        a = alliances[n]
        spec = plan.cruise_formation if a.objective is None else _objective(plan, a).formation
        b = _join(plan, idx, a, sysid, spec, None)
        alliances[n] = b
        return replace(state, alliances=tuple(alliances)), [
            _readmitted(t, sysid, b, f"alliance {a.id}")
        ]
    offsets, leader = form(plan, idx, (sysid,), plan.cruise_formation, None)
    group = Alliance(state.next_id, None, (sysid,), leader, offsets, Stage.FORMATION, t)
    state = replace(state, alliances=(*alliances, group), next_id=state.next_id + 1)
    return state, [_readmitted(t, sysid, group, f"a group of its own, alliance {group.id}")]


def _objective(plan: MissionPlan, a: Alliance) -> ObjectiveSpec:
    assert a.objective is not None
    return plan.objectives[a.objective]


def _join(
    plan: MissionPlan,
    idx: Index,
    a: Alliance,
    sysid: int,
    spec: FormationSpec,
    heading: float | None,
) -> Alliance:
    members = (*a.members, sysid)
    offsets, elected = form(plan, idx, members, spec, heading)
    # the leader flying the alliance stays: ICCM elects on a loss, and a new leader mid-task
    # swaps places with the old one at the objective (seen: two UAVs 4.3 m apart)
    leader = a.leader if a.leader in a.members else elected
    return replace(a, members=members, offsets=offsets, leader=leader)


def _readmitted(t: float, sysid: int, a: Alliance, where: str) -> Event:
    return event(
        t,
        "vehicle_readmitted",
        f"vehicle {sysid} back in {where}; leader {a.leader}",
        sysid=sysid,
        alliance=a.id,
        members=list(a.members),
        leader=a.leader,
    )
