"""The phase machine's decision for one step: each alliance's navigation goal and the
guidance the control law flies (docs/algorithm.md section 8.9), from the mission state."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from gcs_alliance.core.control import Guidance
from gcs_alliance.core.mission_state import (
    Alliance,
    Decision,
    Event,
    Index,
    MissionPlan,
    MissionState,
    Stage,
)
from gcs_alliance.core.navigation import Goal, GoTo, Heading, Hold, Orbit, nav_velocity


def _goal(plan: MissionPlan, a: Alliance, fixed_wing: bool) -> Goal:
    if a.stage is Stage.FORMATION:
        return Heading(plan.cruise_heading)
    if a.stage is Stage.FINAL:
        return Heading(plan.final_formation.heading)
    if a.escape and a.stage in (Stage.TRANSIT, Stage.RETURN):
        return GoTo(a.escape[0])  # the escape's next sub-goal
    if a.stage is Stage.RETURN:
        return GoTo(plan.regroup_point)
    if a.stage is Stage.WAIT:
        return Orbit(plan.regroup_point, 0.5 * plan.regroup_radius, 1)
    assert a.objective is not None
    obj = plan.objectives[a.objective]
    if a.stage is Stage.TRANSIT:
        return GoTo(obj.position)
    if obj.task_kind == "hold" and not fixed_wing:
        return Hold(obj.position)
    return Orbit(obj.position, obj.orbit_radius, a.orbit_direction)


def decide(
    plan: MissionPlan, state: MissionState, idx: Index, events: tuple[Event, ...]
) -> Decision:
    snap = idx.snap
    n = snap.sysids.size
    alliance = np.full(n, -1, dtype=np.intp)
    leader = np.full(n, -1, dtype=np.intp)
    offsets = np.zeros((n, 2))
    nav = np.full((n, 2), np.nan)
    altitude = np.full(n, plan.altitude)
    navigating: NDArray[np.bool_] | None = None
    fixed = dict(zip(plan.sysids, plan.fixed_wing or (True,) * len(plan.sysids), strict=True))
    for k, a in enumerate(state.alliances):
        rows = [idx.row[m] for m in a.members]
        lead_row = idx.row[a.leader]
        alliance[rows] = k
        leader[rows] = lead_row
        offsets[rows] = np.asarray(a.offsets)
        altitude[rows] = plan.altitude + a.layer * plan.altitude_step
        goal = _goal(plan, a, fixed.get(a.leader, True))
        nav[lead_row] = nav_velocity(goal, snap.positions[lead_row], plan.cruise_speed)
        for w in a.followers:
            if w.escape:  # a follower's escape: it flies to its next sub-goal on its own
                row = idx.row[w.sysid]
                if navigating is None:
                    navigating = np.zeros(n, dtype=bool)
                navigating[row] = True
                nav[row] = nav_velocity(GoTo(w.escape[0]), snap.positions[row], plan.cruise_speed)
    guidance = Guidance(alliance, leader, offsets, nav, altitude)
    if navigating is not None:
        guidance = replace(guidance, navigating=navigating)
    count = sum(1 for a in state.alliances if a.members)
    ids = tuple(a.id for a in state.alliances)
    return Decision(state.phase, guidance, events, count, ids)
