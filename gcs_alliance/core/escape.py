"""Stagnation and the escape from the potential field's local minima (docs/obstacles.md): a
leader that makes no progress toward its goal for a while is stalled, and flies virtual
sub-goals around the no-fly zones. Pure; the phase machine (:mod:`gcs_alliance.core.phases`)
calls :func:`track_progress` once per alliance and step where the plan asks for it."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from gcs_alliance.core.dynamics import FloatArray
from gcs_alliance.core.mission_state import (
    Alliance,
    Event,
    MissionPlan,
    Stage,
    dist,
    event,
    obj_name,
)
from gcs_alliance.core.obstacles import (
    ObstacleField,
    clearance,
    plan_path_graded,
    segment_clearance,
    signed_distance,
)


def goal_point(plan: MissionPlan, a: Alliance) -> tuple[float, float] | None:
    """The point an alliance flies to in transit or on return (None in other stages)."""
    if a.stage is Stage.TRANSIT and a.objective is not None:
        return plan.objectives[a.objective].position
    if a.stage is Stage.RETURN:
        return plan.regroup_point
    return None


def track_progress(
    plan: MissionPlan, a: Alliance, lead: FloatArray, t: float, events: list[Event]
) -> Alliance:
    """The stagnation detector and the escape's bookkeeping for one alliance."""
    goal = goal_point(plan, a)
    if goal is None:
        if a.progress is None and not a.escape and a.stalled_at is None:
            return a
        return replace(a, progress=None, stalled_at=None, escape=())
    d = dist(lead, goal)
    if a.progress is None or a.progress[0] != a.stage.value:
        return replace(a, progress=(a.stage.value, d, t), stalled_at=None, escape=())
    _, best, since = a.progress
    if a.escape:
        a = advance_escape(plan, a, lead, goal, t)
    if d < best - plan.stall_progress:
        if a.stalled_at is not None:
            began = a.stalled_at
            events.append(
                event(
                    t,
                    "escaped",
                    f"alliance {a.id}: leader {a.leader} progressing to "
                    f"{_goal_name(plan, a)} again after {t - began:.0f} s without progress, "
                    f"at [{lead[0]:.0f}, {lead[1]:.0f}]",
                    alliance=a.id,
                    objective=obj_name(plan, a.objective),
                    leader=a.leader,
                    vehicle=a.leader,
                    role="leader",
                    position_m=[float(lead[0]), float(lead[1])],
                    distance_m=d,
                    stalled_since=began,
                    stalled_s=t - began,
                )
            )
        return replace(a, progress=(a.stage.value, d, t), stalled_at=None)
    if a.stalled_at is None and t - since >= plan.stall_time:
        route = escape_route(plan, lead, goal) if plan.escape else None
        near = ""
        data: dict[str, Any] = {}
        if plan.obstacles is not None and plan.obstacles.count:
            c = clearance(lead[None], plan.obstacles)[0]
            k = int(np.argmin(signed_distance(lead[None], plan.obstacles)[0][0]))
            near = f", {c:.0f} m from no-fly zone {plan.obstacles.names[k]}"
            data = {"obstacle": plan.obstacles.names[k], "obstacle_clearance_m": float(c)}
        events.append(
            event(
                t,
                "stalled",
                f"alliance {a.id}: leader {a.leader} stalled at [{lead[0]:.0f}, "
                f"{lead[1]:.0f}], {d:.0f} m from {_goal_name(plan, a)}{near}: no "
                f"{plan.stall_progress:g} m of progress since {since:.1f} s"
                + (f"; escaping by {len(route[0])} sub-goal(s)" if route else ""),
                alliance=a.id,
                objective=obj_name(plan, a.objective),
                leader=a.leader,
                vehicle=a.leader,
                role="leader",
                position_m=[float(lead[0]), float(lead[1])],
                distance_m=d,
                best_distance_m=best,
                stalled_since=since,
                escape=[list(p) for p in route[0]] if route else None,
                **data,
            )
        )
        a = replace(a, stalled_at=since)
        if route:
            a = replace(a, escape=route[0], escape_clearance=route[1])
        return a
    if plan.escape and a.stalled_at is not None and not a.escape and t - since >= plan.stall_time:
        # Still no progress stall_time after the sub-goals were flown: plan again from here.
        attempt = int((t - a.stalled_at) // plan.stall_time)
        route = escape_route(plan, lead, goal, attempt=attempt)
        if route:
            events.append(
                event(
                    t,
                    "escape_replanned",
                    f"alliance {a.id}: still stalled; {len(route[0])} new sub-goal(s)",
                    alliance=a.id,
                    objective=obj_name(plan, a.objective),
                    vehicle=a.leader,
                    role="leader",
                    position_m=[float(lead[0]), float(lead[1])],
                    escape=[list(p) for p in route[0]],
                )
            )
            return replace(
                a,
                progress=(a.stage.value, d, t),
                escape=route[0],
                escape_clearance=route[1],
            )
    return a


def _goal_name(plan: MissionPlan, a: Alliance) -> str:
    return (
        "the regroup point"
        if a.objective is None or a.stage is Stage.RETURN
        else (plan.objectives[a.objective].name)
    )


def advance_escape(
    plan: MissionPlan, a: Alliance, lead: FloatArray, goal: tuple[float, float], t: float
) -> Alliance:
    """Drop the sub-goals reached (within escape_accept) or made needless (the next one, or
    the goal after the last, is in straight view at half the planned clearance). When the
    last goes, the stall clock restarts: a new plan only after stall_time more without
    progress."""
    route = list(a.escape)
    while route:
        nxt = route[1] if len(route) > 1 else goal
        reached = dist(lead, route[0]) <= plan.escape_accept
        visible = False
        if not reached and plan.obstacles is not None and plan.obstacles.count:
            need = 0.5 * a.escape_clearance
            visible = bool(
                segment_clearance(lead[None], np.asarray(nxt)[None], plan.obstacles)[0] >= need
            )
        if not (reached or visible):
            break
        route.pop(0)
    if len(route) == len(a.escape):
        return a
    if not route and a.stalled_at is not None:
        d = dist(lead, goal)
        return replace(a, escape=(), progress=(a.stage.value, d, t))
    return replace(a, escape=tuple(route))


def escape_clearances(plan: MissionPlan, obs: ObstacleField) -> tuple[float, ...]:
    """The clearances the escape plans its sub-goals with, largest first: the repulsion's
    range rho_0, half of it, twice the guard's buffer b, b; none below the clearance a
    vehicle at cruise speed needs beside a zone, R + b (R = ``plan.cruise_turn_radius``),
    which is then the last grade. A leg with less passes between two zones closer than
    2 (R + b), where no turning circle at that speed is free (docs/obstacles.md, the
    guard): the guard turns the vehicle away from the gap, and it circles before it for
    ever (a leader in a pocket of three zones did, 2026-12-17)."""
    c, b = obs.influence_m, obs.buffer_m
    floor = plan.cruise_turn_radius + b
    grades = tuple(g for g in (c, 0.5 * c, 2.0 * b, b) if g > floor)
    return (*grades, floor)


def escape_route(
    plan: MissionPlan,
    lead: FloatArray,
    goal: tuple[float, float],
    attempt: int = 0,
) -> tuple[tuple[tuple[float, float], ...], float] | None:
    """The virtual sub-goals of the escape (docs/obstacles.md) from ``lead`` to ``goal`` and
    the clearance they keep, without the goal itself; None when there are none.

    When a no-fly zone blocks the straight line, the vertices of the shortest path around the
    zones grown by the largest clearance that has one (the influence range of the repulsion,
    then half, then the guard's buffer): a visibility graph. When none does (the block is
    other vehicles, as two alliances head-on), one side-step sub-goal escape_detour to the
    right of the course and as far ahead (to the left on every other attempt, or when the
    right is in a zone), as vessels keep to starboard."""
    obs = plan.obstacles
    g = np.asarray(goal, dtype=np.float64)
    if obs is not None and obs.count:
        straight = segment_clearance(lead[None], g[None], obs)[0]
        if straight < obs.buffer_m:
            found = plan_path_graded(lead, g, obs, escape_clearances(plan, obs), strict_ends=True)
            if found is not None and len(found[0]) > 1:
                return found[0][:-1], found[1]
    course = g - lead
    norm = float(np.hypot(*course))
    if norm < 1e-6:
        return None
    e = course / norm
    right = np.array([-e[1], e[0]])
    sides = (1.0, -1.0) if attempt % 2 == 0 else (-1.0, 1.0)
    step = min(plan.escape_detour, 0.5 * norm)
    for side in sides:
        p = lead + step * (e + side * right)
        if (
            obs is not None
            and obs.count
            and (segment_clearance(lead[None], p[None], obs)[0] < obs.buffer_m)
        ):
            continue
        return ((float(p[0]), float(p[1])),), 0.0
    return None
