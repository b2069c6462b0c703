"""The mission's phases as an explicit, pure state machine (issue 2; docs/algorithm.md §5, 7, 11).

    cruise -> (objective detected) -> partition (ACPPA) and election (ICCM)
           -> alliances fly to their objectives -> task at the zone (orbit or hold)
           -> regroup (fly to the regroup point, wait there) -> final formation -> done

plus, at any time: leader lost -> re-election; member lost -> repair (recruit a PAM) or report
the shortfall; timeout -> failed.

:func:`start` and :func:`step` take a :class:`FleetSnapshot` (the fleet's state at one instant
of vehicle time, docs/algorithm.md §2) and return the new :class:`MissionState` and a
:class:`Decision` (guidance and events); simulator and ground station drive this very code.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from gcs_alliance.core.acppa import acppa_partition
from gcs_alliance.core.decide import decide
from gcs_alliance.core.escape import escape_route, track_progress
from gcs_alliance.core.follower_escape import track_followers
from gcs_alliance.core.metrics import mean_pair_formation_error
from gcs_alliance.core.mission_state import (
    Alliance,
    Decision,
    Event,
    FleetSnapshot,
    FormationSpec,
    Index,
    MissionPlan,
    MissionState,
    ObjectiveSpec,
    ObjectiveStatus,
    Phase,
    Stage,
    dist,
    elect,
    event,
    form,
    heading_to,
    obj_name,
)

__all__ = [
    "Alliance",
    "Decision",
    "Event",
    "FleetSnapshot",
    "FormationSpec",
    "MissionPlan",
    "MissionState",
    "ObjectiveSpec",
    "ObjectiveStatus",
    "Phase",
    "Stage",
    "add_objective",
    "escape_route",
    "start",
    "step",
]


def start(plan: MissionPlan, snap: FleetSnapshot) -> tuple[MissionState, Decision]:
    """The mission at its first snapshot: every live vehicle in one cruise formation."""
    idx = Index(snap)
    members = tuple(int(s) for s, ok in zip(snap.sysids, snap.alive, strict=True) if ok)
    offsets, leader = form(plan, idx, members, plan.cruise_formation, None)
    cruise = Alliance(0, None, members, leader, offsets, Stage.FORMATION, snap.time)
    state = MissionState(
        phase=Phase.CRUISE,
        started_at=snap.time,
        alliances=(cruise,),
        objectives=tuple(ObjectiveStatus.PENDING for _ in plan.objectives),
        next_id=1,
    )
    events = [
        event(
            snap.time,
            "mission_started",
            f"mission started: {len(members)} UAVs in formation, leader {leader}",
            members=list(members),
            leader=leader,
        )
    ]
    return _finish_step(plan, state, idx, events, activate=True)


def step(
    plan: MissionPlan, state: MissionState, snap: FleetSnapshot
) -> tuple[MissionState, Decision]:
    """Advance the mission to the snapshot's time."""
    idx = Index(snap)
    events: list[Event] = []
    if state.phase in (Phase.DONE, Phase.FAILED):
        return state, decide(plan, state, idx, ())
    state = _handle_losses(plan, state, idx, events)
    return _finish_step(plan, state, idx, events, activate=True)


def _finish_step(
    plan: MissionPlan, state: MissionState, idx: Index, events: list[Event], activate: bool
) -> tuple[MissionState, Decision]:
    t = idx.snap.time
    if activate:
        state = _activate_objectives(plan, state, idx, events)
    state = _partition(plan, state, idx, events)
    state = _advance_stages(plan, state, idx, events)
    state = _merge_or_finish(plan, state, idx, events)
    if state.phase not in (Phase.DONE, Phase.FAILED) and t - state.started_at > plan.max_time:
        state = replace(state, phase=Phase.FAILED, finished_at=t)
        events.append(
            event(
                t,
                "mission_failed",
                f"mission timed out after {plan.max_time:g} s",
                reason="timeout",
            )
        )
    phase = _phase_of(state)
    if phase is not state.phase:
        state = replace(state, phase=phase)
    return state, decide(plan, state, idx, tuple(events))


def _phase_of(state: MissionState) -> Phase:
    if state.phase in (Phase.DONE, Phase.FAILED):
        return state.phase
    stages = {a.stage for a in state.alliances}
    if Stage.FINAL in stages:
        return Phase.FINAL
    if stages & {Stage.TRANSIT, Stage.TASK}:
        return Phase.TASKING
    if stages & {Stage.RETURN, Stage.WAIT}:
        return Phase.REGROUP
    return Phase.CRUISE


# --- losses -------------------------------------------------------------------------------


def _handle_losses(
    plan: MissionPlan, state: MissionState, idx: Index, events: list[Event]
) -> MissionState:
    t = idx.snap.time
    alive = {int(s) for s, ok in zip(idx.snap.sysids, idx.snap.alive, strict=True) if ok}
    known = set(idx.row)
    newly_lost = {
        m for a in state.alliances for m in a.members if m not in alive or m not in known
    } - state.lost
    if not newly_lost:
        return state
    lost = state.lost | newly_lost
    for s in sorted(newly_lost):
        events.append(event(t, "vehicle_lost", f"vehicle {s} lost", sysid=s))
    alliances: list[Alliance] = []
    objectives = list(state.objectives)
    for a in state.alliances:
        gone = [m for m in a.members if m in newly_lost]
        if not gone:
            alliances.append(a)
            continue
        b = _without(plan, idx, a, newly_lost, "leader_lost", events)
        if b is None:
            events.append(
                event(
                    t,
                    "alliance_lost",
                    f"alliance {a.id} lost all its members",
                    alliance=a.id,
                    objective=obj_name(plan, a.objective),
                )
            )
            k = a.objective
            if k is not None and objectives[k] is ObjectiveStatus.ASSIGNED:
                # Nobody serves it now: open again, to be staffed like a new detection.
                objectives[k] = ObjectiveStatus.ACTIVE
                events.append(
                    event(
                        t,
                        "objective_reopened",
                        f"objective {obj_name(plan, k)} open again: its alliance was lost",
                        objective=obj_name(plan, k),
                    )
                )
            continue
        alliances.append(b)
    state = replace(state, alliances=tuple(alliances), objectives=tuple(objectives), lost=lost)
    return _repair(plan, state, idx, events)


def _without(
    plan: MissionPlan,
    idx: Index,
    a: Alliance,
    gone: set[int] | frozenset[int],
    reason: str,
    events: list[Event],
) -> Alliance | None:
    """``a`` without the members in ``gone`` (None if nobody is left), with a new leader by
    ICCM (docs/algorithm.md §7) if its leader was among them; ``reason``: ``leader_lost`` or
    ``membership``."""
    keep = [i for i, m in enumerate(a.members) if m not in gone]
    if len(keep) == len(a.members):
        return a
    if not keep:
        return None
    members = tuple(a.members[i] for i in keep)
    b = replace(a, members=members, offsets=tuple(a.offsets[i] for i in keep))
    if a.leader in gone:
        leader = elect(plan, idx, members)
        b = replace(b, leader=leader)
        why = f"leader {a.leader} lost, new leader" if reason == "leader_lost" else "new leader"
        events.append(
            event(
                idx.snap.time,
                "leader_elected",
                f"alliance {a.id}: {why} {leader}",
                alliance=a.id,
                leader=leader,
                previous=a.leader,
                objective=obj_name(plan, a.objective),
                reason=reason,
            )
        )
    return b


def _repair(
    plan: MissionPlan, state: MissionState, idx: Index, events: list[Event]
) -> MissionState:
    """Alliances short of their objective's requirement recruit the nearest PAMs of the cruise
    group, or report the shortfall (docs/algorithm.md §5: never silently)."""
    t = idx.snap.time
    alliances = list(state.alliances)
    for n, a in enumerate(alliances):
        if a.objective is None or a.stage not in (Stage.TRANSIT, Stage.TASK):
            continue
        need = plan.objectives[a.objective].required - len(a.members)
        if need <= 0:
            continue
        pool = _pams(tuple(alliances), need)
        target = plan.objectives[a.objective].position
        pool.sort(key=lambda mc: (dist(idx.pos([mc[0]])[0], target), mc[0]))
        recruits = pool[:need]
        if recruits:
            for m, c in recruits:
                # An emptied group stays as an empty placeholder until the end of the loop.
                rest = _without(plan, idx, alliances[c], {m}, "membership", events)
                alliances[c] = rest or replace(alliances[c], members=(), offsets=())
            members = a.members + tuple(m for m, _ in recruits)
            spec = plan.objectives[a.objective].formation
            offsets, leader = form(plan, idx, members, spec, heading_to(idx, members, target))
            alliances[n] = replace(a, members=members, offsets=offsets, leader=leader)
            events.append(
                event(
                    t,
                    "alliance_repaired",
                    f"alliance {a.id} ({obj_name(plan, a.objective)}) recruited "
                    f"{', '.join(str(m) for m, _ in recruits)}; leader {leader}",
                    alliance=a.id,
                    objective=obj_name(plan, a.objective),
                    recruited=[m for m, _ in recruits],
                    members=list(members),
                    leader=leader,
                )
            )
        if need - len(recruits) > 0:
            events.append(
                event(
                    t,
                    "alliance_short",
                    f"alliance {a.id} ({obj_name(plan, a.objective)}) is "
                    f"{need - len(recruits)} UAV(s) short of "
                    f"{plan.objectives[a.objective].required}"
                    " and no PAM is left; it carries on",
                    alliance=a.id,
                    objective=obj_name(plan, a.objective),
                    missing=need - len(recruits),
                )
            )
    return replace(state, alliances=tuple(a for a in alliances if a.members))


# --- objectives and partition --------------------------------------------------------------


def _activate_objectives(
    plan: MissionPlan, state: MissionState, idx: Index, events: list[Event]
) -> MissionState:
    t = idx.snap.time
    status = list(state.objectives)
    if ObjectiveStatus.PENDING not in status:
        return state
    alive = idx.snap.alive
    for k, obj in enumerate(plan.objectives):
        if status[k] is not ObjectiveStatus.PENDING:
            continue
        recruiter: int | None = None
        if obj.detection_radius is not None and np.any(alive):
            d = np.hypot(*(idx.snap.positions[alive] - np.asarray(obj.position)).T)
            i = int(np.argmin(d))
            if d[i] <= obj.detection_radius:
                recruiter = int(idx.snap.sysids[alive][i])
        timed = obj.activation_time is not None and t - state.started_at >= obj.activation_time
        if recruiter is None and not timed:
            continue
        status[k] = ObjectiveStatus.ACTIVE
        how = f"detected by vehicle {recruiter}" if recruiter is not None else "activated by time"
        events.append(
            event(
                t,
                "objective_detected",
                f"objective {obj.name} {how}",
                objective=obj.name,
                recruiter=recruiter,
                required=obj.required,
            )
        )
    objectives = tuple(status)
    return state if objectives == state.objectives else replace(state, objectives=objectives)


def _pams(alliances: tuple[Alliance, ...], needed: int) -> list[tuple[int, int]]:
    """(sysid, alliance position) of the PAMs (docs/algorithm.md §1): first the members of groups
    without an objective (the cruise group, flying on or already regrouping), then, only when
    they are too few for ``needed``, members of alliances whose task is done (they may serve a
    waiting objective, or fill a short alliance, before they regroup)."""
    free = [
        n for n, a in enumerate(alliances) if a.objective is None and a.stage is not Stage.FINAL
    ]
    done = [
        n
        for n, a in enumerate(alliances)
        if a.objective is not None and a.stage in (Stage.RETURN, Stage.WAIT)
    ]
    pams: list[tuple[int, int]] = []
    for tier in (free, done):
        pams += [(m, n) for n in tier for m in alliances[n].members]
        if len(pams) >= needed:
            break
    return pams


def _partition(
    plan: MissionPlan, state: MissionState, idx: Index, events: list[Event]
) -> MissionState:
    """ACPPA (docs/algorithm.md §6) over the PAMs and the active objectives, ICCM in each new
    alliance (docs/algorithm.md §7). Objectives that cannot be staffed wait, reported once."""
    t = idx.snap.time
    active = [k for k, s in enumerate(state.objectives) if s is ObjectiveStatus.ACTIVE]
    if not active:
        return state
    pams = _pams(state.alliances, sum(plan.objectives[k].required for k in active))
    # Serve the active objectives in order while the PAMs suffice; the rest wait.
    chosen: list[int] = []
    budget = len(pams)
    for k in active:
        if plan.objectives[k].required <= budget:
            chosen.append(k)
            budget -= plan.objectives[k].required
    waiting = frozenset(active) - frozenset(chosen)
    for k in sorted(waiting - state.waiting_reported):
        obj = plan.objectives[k]
        events.append(
            event(
                t,
                "objective_waiting",
                f"objective {obj.name} needs {obj.required} UAVs, {budget} free: waiting",
                objective=obj.name,
                required=obj.required,
                available=budget,
            )
        )
    state = replace(state, waiting_reported=state.waiting_reported | waiting)
    if not chosen:
        return state
    pam_ids = [m for m, _ in pams]
    rng = np.random.default_rng([plan.seed, state.partitions])
    part = acppa_partition(
        idx.pos(pam_ids),
        np.array([plan.objectives[k].position for k in chosen], dtype=float),
        np.array([plan.objectives[k].required for k in chosen]),
        d_commu=plan.d_commu,
        v_max=plan.v_max,
        rng=rng,
        alpha=plan.alpha,
        beta=plan.beta,
        ants=plan.ants,
        max_rounds=plan.max_rounds,
        iterations=plan.iterations,
    )
    taken = {pam_ids[i]: chosen[int(a)] for i, a in enumerate(part.assignment) if a >= 0}
    # Remove the recruits from their source alliances; re-elect where a leader left.
    alliances: list[Alliance] = []
    recruited = set(taken)
    for a in state.alliances:
        b = _without(plan, idx, a, recruited, "membership", events)
        if b is not None:
            alliances.append(b)
    status = list(state.objectives)
    next_id = state.next_id
    layer = max((a.layer for a in alliances), default=0)
    for k in chosen:
        obj = plan.objectives[k]
        members = tuple(sorted(m for m, kk in taken.items() if kk == k))
        heading = heading_to(idx, members, obj.position)
        offsets, leader = form(plan, idx, members, obj.formation, heading)
        layer += 1
        alliances.append(
            Alliance(next_id, k, members, leader, offsets, Stage.TRANSIT, t, layer=layer)
        )
        eta = max(dist(p, obj.position) for p in idx.pos(members)) / plan.v_max
        events.append(
            event(
                t,
                "alliance_formed",
                f"alliance {next_id} for {obj.name}: members {list(members)}, leader {leader}",
                alliance=next_id,
                objective=obj.name,
                members=list(members),
                leader=leader,
                eta_s=eta,
                makespan_s=part.makespan_s,
            )
        )
        next_id += 1
        status[k] = ObjectiveStatus.ASSIGNED
    return replace(
        state,
        alliances=tuple(alliances),
        objectives=tuple(status),
        next_id=next_id,
        partitions=state.partitions + 1,
        waiting_reported=state.waiting_reported - frozenset(chosen),
    )


# --- stages -----------------------------------------------------------------------------


def _advance_stages(
    plan: MissionPlan, state: MissionState, idx: Index, events: list[Event]
) -> MissionState:
    t = idx.snap.time
    status = list(state.objectives)
    open_objectives = any(s in (ObjectiveStatus.PENDING, ObjectiveStatus.ACTIVE) for s in status)
    alliances = []
    for a in state.alliances:
        lead_pos = idx.pos([a.leader])[0]
        k = a.objective
        if k is not None and a.stage in (Stage.TRANSIT, Stage.TASK):
            obj = plan.objectives[k]
            arrived = dict(a.arrivals)
            for m, p in zip(a.members, idx.pos(a.members), strict=True):
                if m not in arrived and dist(p, obj.position) <= obj.zone_radius:
                    arrived[m] = t
            if len(arrived) != len(a.arrivals):
                a = replace(a, arrivals=tuple(sorted(arrived.items())))
            if a.stage is Stage.TRANSIT and dist(lead_pos, obj.position) <= obj.zone_radius:
                # The direction is the objective's, not the sign of the leader's turn: a leader
                # flying straight at the centre would make it a coin toss.
                a = replace(a, stage=Stage.TASK, since=t, orbit_direction=obj.orbit_direction)
                events.append(
                    event(
                        t,
                        "task_started",
                        f"alliance {a.id} at {obj.name}: task started",
                        alliance=a.id,
                        objective=obj.name,
                    )
                )
            elif a.stage is Stage.TASK and t - a.since >= obj.task_duration:
                times = [tt for _, tt in a.arrivals]
                spread = (max(times) - min(times)) if times else math.nan
                a = replace(a, stage=Stage.RETURN, since=t)
                status[k] = ObjectiveStatus.DONE
                events.append(
                    event(
                        t,
                        "task_done",
                        f"alliance {a.id} done at {obj.name}; regrouping",
                        alliance=a.id,
                        objective=obj.name,
                        members=list(a.members),
                        leader=a.leader,
                        arrival_spread_s=spread,
                        arrivals={str(m): tt for m, tt in a.arrivals},
                    )
                )
        elif a.stage is Stage.FORMATION and not open_objectives and a.members:
            a = replace(a, stage=Stage.RETURN, since=t)
            events.append(
                event(
                    t,
                    "regroup",
                    f"alliance {a.id}: no objective left for it; regrouping",
                    alliance=a.id,
                )
            )
        if a.stage is Stage.RETURN and dist(lead_pos, plan.regroup_point) <= plan.regroup_radius:
            a = replace(a, stage=Stage.WAIT, since=t, orbit_direction=1)
            events.append(
                event(t, "at_regroup", f"alliance {a.id} at the regroup point", alliance=a.id)
            )
        if plan.detect_stalls:
            a = track_progress(plan, a, lead_pos, t, events)
            a = track_followers(plan, a, idx, lead_pos, t, events)
        alliances.append(a)
    new_alliances, objectives = tuple(alliances), tuple(status)
    if objectives == state.objectives and all(
        b is a for a, b in zip(state.alliances, new_alliances, strict=True)
    ):
        return state  # nothing moved on: no new state object
    return replace(state, alliances=new_alliances, objectives=objectives)


def _merge_or_finish(
    plan: MissionPlan, state: MissionState, idx: Index, events: list[Event]
) -> MissionState:
    t = idx.snap.time
    if state.phase in (Phase.DONE, Phase.FAILED):
        return state
    stages = {a.stage for a in state.alliances}
    all_done = all(s is ObjectiveStatus.DONE for s in state.objectives)
    # The escape waits for followers still far behind a zone (only with zones): docs/obstacles.md
    waiting = plan.escape and any(a.followers for a in state.alliances)
    if all_done and stages == {Stage.WAIT} and not waiting:
        members = tuple(sorted(m for a in state.alliances for m in a.members))
        f = plan.final_formation
        offsets, leader = form(plan, idx, members, f, None)
        final = Alliance(state.next_id, None, members, leader, offsets, Stage.FINAL, t)
        events.append(
            event(
                t,
                "regrouped",
                f"{len(state.alliances)} alliance(s) regrouped into one: "
                f"{len(members)} UAVs in {f.shape}, leader {leader}",
                alliance=final.id,
                members=list(members),
                leader=leader,
                shape=f.shape,
            )
        )
        return replace(
            state, alliances=(final,), next_id=state.next_id + 1, merged_at=t, phase=Phase.FINAL
        )
    if stages != {Stage.FINAL} or state.merged_at is None:
        return state
    final = state.alliances[0]
    error = mean_pair_formation_error(idx.pos(final.members), np.array(final.offsets))
    settled = state.settled_since
    if error <= plan.formation_tolerance:
        settled = t if settled is None else settled
        if t - settled >= plan.settle_time:
            events.append(
                event(
                    t,
                    "mission_done",
                    f"final formation held within {plan.formation_tolerance:g} m for "
                    f"{plan.settle_time:g} s: mission complete",
                    formation_error_m=error,
                )
            )
            return replace(state, phase=Phase.DONE, settled_since=settled, finished_at=t)
    else:
        settled = None
    if t - state.merged_at > plan.max_final_time:
        events.append(
            event(
                t,
                "mission_failed",
                f"final formation did not settle within {plan.max_final_time:g} s "
                f"(error {error:.1f} m)",
                reason="not_settled",
                formation_error_m=error,
            )
        )
        return replace(state, phase=Phase.FAILED, finished_at=t)
    return state if settled == state.settled_since else replace(state, settled_since=settled)


def add_objective(
    plan: MissionPlan, state: MissionState, objective: ObjectiveSpec
) -> tuple[MissionPlan, MissionState]:
    """A new objective during the mission (an operator's click, issue 12): appended to the
    plan and to the state as pending, so the next :func:`step` activates it by its own rule
    (detection radius or activation time, counted from ``state.started_at``) and partitions
    the PAMs for it like any other. Raises ``ValueError`` once the fleet is in its final
    formation or the mission is over (nobody would serve it)."""
    if state.phase in (Phase.FINAL, Phase.DONE, Phase.FAILED):
        raise ValueError(f"the mission is {state.phase.value}: no objective can be added")
    if any(o.name == objective.name for o in plan.objectives):
        raise ValueError(f"an objective named {objective.name!r} exists already")
    plan = replace(plan, objectives=(*plan.objectives, objective))
    state = replace(state, objectives=(*state.objectives, ObjectiveStatus.PENDING))
    return plan, state
