"""Stagnation of followers and their escape (docs/obstacles.md, followers): the leader's
stall machinery (:mod:`gcs_alliance.core.escape`) for a follower held behind a no-fly zone
by its slot while its leader has gone on. Pure; the phase machine calls
:func:`track_followers` once per alliance and step where the plan watches stalls.

A follower's goal is its slot, x_L + (p_i - p_L), which moves with the leader. A follower
farther than ``escape_accept`` from it is watched: its best distance to the slot, renewed
when it gets ``stall_progress`` nearer. No renewal for ``stall_time`` while the straight
line to the slot runs within the guard's buffer of a zone is a stall (the zone is what
holds it); with the escape on, the follower then flies the visibility-graph sub-goals
from where it is to where its slot is, on its own (the law treats it as a leader,
:attr:`gcs_alliance.core.control.Guidance.navigating`), and follows its leader again when
they are flown. Planned once per stall and again at most every ``stall_time``, never per
tick.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from gcs_alliance.core.dynamics import FloatArray
from gcs_alliance.core.escape import escape_clearances
from gcs_alliance.core.mission_state import (
    Alliance,
    Event,
    FollowerWatch,
    Index,
    MissionPlan,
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


def track_followers(
    plan: MissionPlan, a: Alliance, idx: Index, lead: FloatArray, t: float, events: list[Event]
) -> Alliance:
    """The stagnation detector and the escape's bookkeeping for the followers of ``a``
    (``lead``: its leader's position, (2,)). Without no-fly zones nothing is watched: the
    law alone brings a follower to its slot (docs/algorithm.md section 8)."""
    obs = plan.obstacles
    if obs is None or not obs.count or len(a.members) < 2:
        if not a.followers:
            return a
        return replace(a, followers=())
    offsets = np.asarray(a.offsets)
    members = np.asarray(a.members)
    slots = lead + offsets - offsets[a.members.index(a.leader)]
    err = np.hypot(*(idx.pos(a.members) - slots).T)
    watched = {w.sysid: w for w in a.followers}
    far = {int(m) for m in members[err > plan.escape_accept]}
    out: list[FollowerWatch] = []
    for k, m in enumerate(a.members):
        if m == a.leader or (m not in far and m not in watched):
            continue
        w = watched.get(m)
        if w is None:
            out.append(FollowerWatch(m, float(err[k]), t))
            continue
        pos = idx.pos([m])[0]
        nw = _watch(plan, obs, a, w, pos, slots[k], lead, float(err[k]), t, events)
        if nw is not None:
            out.append(nw)
    followers = tuple(out)
    if len(followers) == len(a.followers) and all(
        x is y for x, y in zip(followers, a.followers, strict=True)
    ):
        return a
    return replace(a, followers=followers)


def _watch(
    plan: MissionPlan,
    obs: ObstacleField,
    a: Alliance,
    w: FollowerWatch,
    pos: FloatArray,
    slot: FloatArray,
    lead: FloatArray,
    d: float,
    t: float,
    events: list[Event],
) -> FollowerWatch | None:
    """One watched follower's next record (None: back within ``escape_accept`` of its slot,
    no longer watched)."""
    if w.escape:
        w = _advance(plan, obs, w, pos, slot, d, t)
    back = d <= plan.escape_accept
    if back or d < w.best - plan.stall_progress:
        if w.stalled_at is not None:
            events.append(_escaped(plan, a, w, pos, d, t))
        if back:
            return None
        return replace(w, best=d, since=t, stalled_at=None)
    if t - w.since < plan.stall_time or (w.stalled_at is not None and w.escape):
        return w
    # Held by a zone: the straight line to its slot runs within the guard's buffer of one,
    # the condition under which a leader's escape plans around the zones too.
    held = float(segment_clearance(pos[None], slot[None], obs)[0]) < obs.buffer_m
    if w.stalled_at is None:
        if not held:
            return w  # far and slow, but no zone is in its way: the law's own business
        route = follower_route(plan, obs, pos, slot, lead) if plan.escape else None
        events.append(_stalled(plan, obs, a, w, pos, d, t, route))
        w = replace(w, stalled_at=w.since, since=t)
    else:
        # Still no progress stall_time after its sub-goals were flown (or none was found).
        route = follower_route(plan, obs, pos, slot, lead) if plan.escape and held else None
        if route:
            events.append(
                event(
                    t,
                    "escape_replanned",
                    f"alliance {a.id}: follower {w.sysid} still stalled; "
                    f"{len(route[0])} new sub-goal(s)",
                    escape=[list(p) for p in route[0]],
                    **_who(plan, a, w, pos),
                )
            )
        w = replace(w, since=t, best=min(w.best, d))
    if route:
        w = replace(w, escape=route[0], escape_clearance=route[1])
    return w


def follower_route(
    plan: MissionPlan, obs: ObstacleField, pos: FloatArray, slot: FloatArray, lead: FloatArray
) -> tuple[tuple[tuple[float, float], ...], float] | None:
    """The sub-goals from a follower at ``pos`` to its slot, without the slot, and their
    clearance (the leader's grades, :func:`gcs_alliance.core.escape.escape_clearances`); to
    its leader at ``lead`` instead when the slot is inside a zone grown by the buffer (the
    formation straddles it). None when the straight line is the
    path or there is none. No side step: only a zone makes a follower's stall."""
    goal = slot if float(clearance(slot[None], obs)[0]) >= obs.buffer_m else lead
    found = plan_path_graded(pos, goal, obs, escape_clearances(plan, obs), strict_ends=True)
    if found is None or len(found[0]) < 2:
        return None
    return found[0][:-1], found[1]


def _advance(
    plan: MissionPlan,
    obs: ObstacleField,
    w: FollowerWatch,
    pos: FloatArray,
    slot: FloatArray,
    d: float,
    t: float,
) -> FollowerWatch:
    """Drop the sub-goals reached (within escape_accept) or made needless (the next one, or
    the slot after the last, in straight view at half the planned clearance). When the last
    goes, the stall clock restarts from here."""
    route = list(w.escape)
    while route:
        nxt = np.asarray(route[1] if len(route) > 1 else slot)
        reached = dist(pos, route[0]) <= plan.escape_accept
        if not reached:
            need = 0.5 * w.escape_clearance
            if float(segment_clearance(pos[None], nxt[None], obs)[0]) < need:
                break
        route.pop(0)
    if len(route) == len(w.escape):
        return w
    if not route:
        return replace(w, escape=(), best=d, since=t)
    return replace(w, escape=tuple(route))


def _stalled(
    plan: MissionPlan,
    obs: ObstacleField,
    a: Alliance,
    w: FollowerWatch,
    pos: FloatArray,
    d: float,
    t: float,
    route: tuple[tuple[tuple[float, float], ...], float] | None,
) -> Event:
    c = float(clearance(pos[None], obs)[0])
    k = int(np.argmin(signed_distance(pos[None], obs)[0][0]))
    data: dict[str, Any] = {"obstacle": obs.names[k], "obstacle_clearance_m": c}
    return event(
        t,
        "stalled",
        f"alliance {a.id}: follower {w.sysid} stalled at [{pos[0]:.0f}, {pos[1]:.0f}], "
        f"{d:.0f} m from its slot, {c:.0f} m from no-fly zone {obs.names[k]}: no "
        f"{plan.stall_progress:g} m of progress since {w.since:.1f} s"
        + (f"; escaping by {len(route[0])} sub-goal(s)" if route else ""),
        **_who(plan, a, w, pos),
        distance_m=d,
        best_distance_m=w.best,
        stalled_since=w.since,
        escape=[list(p) for p in route[0]] if route else None,
        **data,
    )


def _escaped(
    plan: MissionPlan, a: Alliance, w: FollowerWatch, pos: FloatArray, d: float, t: float
) -> Event:
    assert w.stalled_at is not None
    began = w.stalled_at
    return event(
        t,
        "escaped",
        f"alliance {a.id}: follower {w.sysid} closing on its slot again after "
        f"{t - began:.0f} s without progress, at [{pos[0]:.0f}, {pos[1]:.0f}]",
        **_who(plan, a, w, pos),
        distance_m=d,
        stalled_since=began,
        stalled_s=t - began,
    )


def _who(plan: MissionPlan, a: Alliance, w: FollowerWatch, pos: FloatArray) -> dict[str, Any]:
    """The fields every follower event carries: whose, where."""
    return {
        "alliance": a.id,
        "objective": obj_name(plan, a.objective),
        "leader": a.leader,
        "vehicle": w.sysid,
        "role": "follower",
        "position_m": [float(pos[0]), float(pos[1])],
    }
