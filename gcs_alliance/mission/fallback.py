"""Fallback routes: what each vehicle flies on its own if the ground station goes silent
(issue 5, items 1 and 4). Pure functions of a validated :class:`Mission`.

Each vehicle's route: take-off at its start; its planned alliance's route to the objective
(a waypoint at its slot of the alliance's formation laid about the objective, heading from
the alliance's start centroid to it; a leg that would cross a no-fly zone goes around it
by the shortest path of ``core.obstacles.plan_path``, docs/obstacles.md); a loiter for the
task duration at the objective (NAV_LOITER_TIME, the orbit radius, negative for
``orbit_direction: anticlockwise``; a ``hold`` task loiters at the slot); its slot of the
final formation about the regroup point; then NAV_LAND there, NAV_RETURN_TO_LAUNCH, or an unlimited
loiter there (``flight.on_done``: land / rtl / hold). Vehicles that no objective needs fly
straight to the regroup point.

Alliances are planned the way the phase machine makes its first partition (docs/algorithm.md §6,
``core.phases._partition``): objectives served in file order while the fleet suffices, ACPPA
over the start positions with the generator seeded ``[seed, 0]``. The real flight partitions
when objectives are detected, on the positions of that moment, so a fallback alliance can differ
from the one flown; the route is the plan a vehicle can finish alone.

Altitudes (above the origin): ``flight.altitude_m + layer * flight.altitude_step_m`` (the
alliance's layer, 1 for the first objective, as the phase machine stacks them, 0 for the
unassigned), plus ``rank * member_separation_m`` within the alliance (rank = position of the
sysid in the alliance), so that vehicles that fly the same circles alone are apart vertically.

Items are MAV_FRAME_GLOBAL_RELATIVE_ALT_INT about the mission origin: NED converted to
latitude/longitude with ``gcs_alliance.core.geodesy`` (``geodesy="wgs84"``) or the
equirectangular sphere a simulator uses (``"flat"``, ``earth_radius_m``; sitl_mock 6371 km).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from gcs_alliance.core.acppa import acppa_partition
from gcs_alliance.core.formations import assign_slots
from gcs_alliance.core.geodesy import EARTH_RADIUS_M, Geodesy, ned_to_latlon_e7
from gcs_alliance.core.obstacles import ObstacleField, plan_path_graded, segment_clearance
from gcs_alliance.mission.items import Item
from gcs_alliance.mission.model import Mission, Origin
from gcs_alliance.mission.plan import formation_spec, obstacle_field

# MAV_CMD and MAV_FRAME numbers (common.xml)
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH = 16, 17, 19, 20
NAV_LAND, NAV_TAKEOFF, NAV_FENCE_POLYGON_VERTEX_INCLUSION, NAV_RALLY_POINT = 21, 22, 5001, 5100
NAV_FENCE_POLYGON_VERTEX_EXCLUSION, NAV_FENCE_CIRCLE_EXCLUSION = 5002, 5004
FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT_INT = 0, 6
MISSION, FENCE, RALLY = 0, 1, 2

WaypointKind = Literal["takeoff", "waypoint", "loiter_time", "loiter_unlim", "land", "rtl"]


@dataclass(frozen=True)
class Waypoint:
    """One step of a route: ``north``/``east`` m in the mission frame, ``altitude`` m above the
    origin; ``hold_s`` (loiter_time) and ``radius_m`` (loiter radius / acceptance radius)."""

    kind: WaypointKind
    north: float
    east: float
    altitude: float
    hold_s: float = 0.0
    radius_m: float = 0.0


@dataclass(frozen=True)
class FallbackRoute:
    """A vehicle's route; ``objective`` is the objective's name (None: straight to regroup),
    ``alliance`` the planned members (sysids)."""

    sysid: int
    objective: str | None
    alliance: tuple[int, ...]
    waypoints: tuple[Waypoint, ...]

    def legs(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """The straight horizontal legs flown between consecutive positioned waypoints
        (the RTL end is not a leg: it flies home, the start, which is checked itself)."""
        pts = [(w.north, w.east) for w in self.waypoints if w.kind != "rtl"]
        return list(itertools.pairwise(pts))

    @property
    def max_altitude(self) -> float:
        return max(w.altitude for w in self.waypoints)


def plan_alliances(m: Mission) -> dict[int, int | None]:
    """sysid -> the index of the objective its alliance serves (None: none needs it), by ACPPA
    over the start positions, as the phase machine's first partition (module docstring)."""
    sysids = list(m.sysids)
    starts = np.array([v.start_m for v in m.fleet], dtype=float)
    chosen: list[int] = []
    budget = len(sysids)
    for k, o in enumerate(m.objectives):
        if o.required_uavs <= budget:
            chosen.append(k)
            budget -= o.required_uavs
    out: dict[int, int | None] = dict.fromkeys(sysids)
    if not chosen:
        return out
    p = m.parameters
    part = acppa_partition(
        starts,
        np.array([m.objectives[k].position_m for k in chosen], dtype=float),
        np.array([m.objectives[k].required_uavs for k in chosen]),
        d_commu=p.d_commu_m,
        v_max=p.v_max_mps,
        rng=np.random.default_rng([m.seed, 0]),
        alpha=p.alpha,
        beta=p.beta,
        ants=m.acppa.ants,
        max_rounds=m.acppa.max_rounds,
        iterations=m.acppa.iterations,
    )
    for i, a in enumerate(part.assignment):
        if a >= 0:
            out[sysids[i]] = chosen[int(a)]
    return out


def _slots_about(
    centre: Sequence[float], starts: np.ndarray, slots: np.ndarray
) -> list[tuple[float, float]]:
    """Formation ``slots`` (n, 2) about ``centre``, one per member by minimum total distance
    from the members' positions ``starts`` (n, 2) relative to their centroid."""
    rel = slots - slots.mean(axis=0)
    assigned = assign_slots(starts - starts.mean(axis=0), rel)
    return [(centre[0] + rel[a, 0], centre[1] + rel[a, 1]) for a in assigned]


def fallback_routes(m: Mission, member_separation_m: float = 10.0) -> dict[int, FallbackRoute]:
    """Every vehicle's fallback route (module docstring), keyed by its id (`Mission.ids`)."""
    plan = plan_alliances(m)
    start = dict(zip(m.ids, (v.start_m for v in m.fleet), strict=True))
    groups: dict[int | None, list[int]] = {}
    for sysid, k in plan.items():
        groups.setdefault(k, []).append(sysid)
    layers = {k: layer for layer, k in enumerate(sorted(g for g in groups if g is not None), 1)}
    fly = m.flight
    transit: dict[int, tuple[float, float]] = {}
    altitude: dict[int, float] = {}
    for k, members in groups.items():
        layer = layers.get(k, 0) if k is not None else 0
        for rank, s in enumerate(sorted(members)):
            altitude[s] = fly.altitude_m + layer * fly.altitude_step_m + rank * member_separation_m
        pos = np.array([start[s] for s in members], dtype=float)
        if k is None:
            for s in members:
                transit[s] = start[s]
            continue
        obj = m.objectives[k]
        c = pos.mean(axis=0)
        heading = math.atan2(obj.position_m[1] - c[1], obj.position_m[0] - c[0])
        slots = formation_spec(obj.formation).slots(len(members), heading)
        for s, slot in zip(members, _slots_about(obj.position_m, pos, slots), strict=True):
            transit[s] = slot
    everyone = list(m.sysids)
    final = formation_spec(m.regroup.formation).slots(len(everyone))
    at_transit = np.array([transit[s] for s in everyone], dtype=float)
    regroup_slots = dict(
        zip(everyone, _slots_about(m.regroup.position_m, at_transit, final), strict=True)
    )
    routes: dict[int, FallbackRoute] = {}
    field = obstacle_field(m)
    for s in everyone:
        k = plan[s]
        alt = altitude[s]
        n0, e0 = start[s]
        wps = [Waypoint("takeoff", n0, e0, alt)]
        if k is not None:
            obj = m.objectives[k]
            tn, te = transit[s]
            wps.append(Waypoint("waypoint", tn, te, alt))
            if obj.task.kind == "orbit":
                on, oe = obj.position_m
                # MAV_CMD_NAV_LOITER_TIME param3: radius, > 0 clockwise, < 0 anticlockwise
                sign = 1.0 if obj.task.orbit_direction == "clockwise" else -1.0
                wps.append(
                    Waypoint(
                        "loiter_time",
                        on,
                        oe,
                        alt,
                        obj.task.duration_s,
                        sign * obj.task.orbit_radius_m,
                    )
                )
            else:
                wps.append(Waypoint("loiter_time", tn, te, alt, obj.task.duration_s, 0.0))
        rn, re = regroup_slots[s]
        wps.append(Waypoint("waypoint", rn, re, alt))
        if fly.on_done == "land":
            wps.append(Waypoint("land", rn, re, 0.0))
        elif fly.on_done == "rtl":
            wps.append(Waypoint("rtl", n0, e0, alt))
        else:
            wps.append(Waypoint("loiter_unlim", rn, re, alt))
        if field is not None:
            wps = _around_obstacles(wps, field)
        alliance = tuple(sorted(g for g, kk in plan.items() if kk == k)) if k is not None else ()
        routes[s] = FallbackRoute(
            s, m.objectives[k].name if k is not None else None, alliance, tuple(wps)
        )
    return routes


def _around_obstacles(wps: list[Waypoint], field: ObstacleField) -> list[Waypoint]:
    """``wps`` with waypoints inserted where a straight leg would come within the guard's
    buffer of a keep-out zone: the shortest path around the zones (``plan_path_graded``, the
    escape's planner), as waypoints at the leg's end altitude. A leg with no way around is
    left as it is (the mission's validation then names it)."""
    out = [wps[0]]
    c = field.influence_m
    for w in wps[1:]:
        prev = out[-1]
        a, b = (prev.north, prev.east), (w.north, w.east)
        blocked = w.kind != "rtl" and a != b
        if blocked and segment_clearance([a], [b], field)[0] < field.buffer_m:
            clearances = (c, 0.5 * c, 2.0 * field.buffer_m, field.buffer_m)
            found = plan_path_graded(a, b, field, clearances)
            if found is not None:
                out += [Waypoint("waypoint", n, e, w.altitude) for n, e in found[0][:-1]]
        out.append(w)
    return out


_COMMANDS: dict[str, int] = {
    "takeoff": NAV_TAKEOFF,
    "waypoint": NAV_WAYPOINT,
    "loiter_time": NAV_LOITER_TIME,
    "loiter_unlim": NAV_LOITER_UNLIM,
    "land": NAV_LAND,
    "rtl": NAV_RETURN_TO_LAUNCH,
}


def _params(w: Waypoint) -> tuple[float, float, float, float]:
    """param1..4 of a route item; param4 (yaw) NaN, "keep the heading", only where ArduPilot
    takes NaN (``items.ardupilot_item_refusal``), else 0."""
    nan = math.nan
    if w.kind == "takeoff":
        return 0.0, 0.0, 0.0, nan
    if w.kind == "waypoint":
        return 0.0, w.radius_m, 0.0, nan
    if w.kind == "loiter_time":
        return w.hold_s, 0.0, w.radius_m, 0.0
    if w.kind == "loiter_unlim":
        return 0.0, 0.0, w.radius_m, nan
    if w.kind == "land":
        return 0.0, 0.0, 0.0, nan
    return 0.0, 0.0, 0.0, 0.0


def route_items(
    route: FallbackRoute,
    origin: Origin,
    *,
    home_item: bool = False,
    home: tuple[float, float] | None = None,
    geodesy: Geodesy = "wgs84",
    earth_radius_m: float = EARTH_RADIUS_M,
) -> tuple[Item, ...]:
    """The route as MISSION items (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT). ``home_item``: an
    ArduPilot vehicle keeps item 0 for its home, so a NAV_WAYPOINT at ``home`` (default: the
    route's take-off point; MAV_FRAME_GLOBAL, AMSL) goes first and the route starts at 1.
    NaN params mean "the autopilot's default" (yaw), as MAVLink specifies."""
    items: list[Item] = []
    if home_item:
        hn, he = home if home is not None else (route.waypoints[0].north, route.waypoints[0].east)
        x, y = ned_to_latlon_e7(hn, he, origin.triple, geodesy, earth_radius_m)
        items.append(Item(0, FRAME_GLOBAL, NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, x, y, origin.alt_m))
    for w in route.waypoints:
        x, y = (
            (0, 0)
            if w.kind == "rtl"
            else ned_to_latlon_e7(w.north, w.east, origin.triple, geodesy, earth_radius_m)
        )
        p1, p2, p3, p4 = _params(w)
        z = 0.0 if w.kind == "rtl" else w.altitude
        items.append(
            Item(
                len(items),
                FRAME_GLOBAL_RELATIVE_ALT_INT,
                _COMMANDS[w.kind],
                int(not items),
                1,
                p1,
                p2,
                p3,
                p4,
                x,
                y,
                z,
            )
        )
    return tuple(items)


def fence_items(
    polygon_m: Sequence[tuple[float, float]],
    origin: Origin,
    geodesy: Geodesy = "wgs84",
    earth_radius_m: float = EARTH_RADIUS_M,
) -> tuple[Item, ...]:
    """An inclusion polygon as FENCE items (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, param1
    the vertex count, MAV_FRAME_GLOBAL)."""
    out = []
    for k, (n, e) in enumerate(polygon_m):
        x, y = ned_to_latlon_e7(n, e, origin.triple, geodesy, earth_radius_m)
        out.append(
            Item(
                k,
                FRAME_GLOBAL,
                NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                0,
                1,
                float(len(polygon_m)),
                0,
                0,
                0,
                x,
                y,
                0.0,
                FENCE,
            )
        )
    return tuple(out)


def exclusion_items(
    m: Mission,
    first_seq: int = 0,
    geodesy: Geodesy = "wgs84",
    earth_radius_m: float = EARTH_RADIUS_M,
) -> tuple[Item, ...]:
    """The no-fly zones as FENCE items, numbered from ``first_seq``: a polygon as
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION items (param1 the vertex count), a circle as one
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION (param1 the radius), MAV_FRAME_GLOBAL. The zone itself
    is sent, not grown by its margin: the autopilot's breach line is the zone, the ground
    station keeps the margin (docs/obstacles.md)."""
    out: list[Item] = []
    for o in m.obstacles:
        if o.polygon_m is not None:
            for n, e in o.polygon_m:
                x, y = ned_to_latlon_e7(n, e, m.origin.triple, geodesy, earth_radius_m)
                out.append(
                    Item(
                        first_seq + len(out),
                        FRAME_GLOBAL,
                        NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                        0,
                        1,
                        float(len(o.polygon_m)),
                        0,
                        0,
                        0,
                        x,
                        y,
                        0.0,
                        FENCE,
                    )
                )
        else:
            assert o.center_m is not None and o.radius_m is not None
            x, y = ned_to_latlon_e7(
                o.center_m[0], o.center_m[1], m.origin.triple, geodesy, earth_radius_m
            )
            out.append(
                Item(
                    first_seq + len(out),
                    FRAME_GLOBAL,
                    NAV_FENCE_CIRCLE_EXCLUSION,
                    0,
                    1,
                    float(o.radius_m),
                    0,
                    0,
                    0,
                    x,
                    y,
                    0.0,
                    FENCE,
                )
            )
    return tuple(out)


def rally_items(
    points_m: Sequence[tuple[float, float]],
    altitude_m: float,
    origin: Origin,
    geodesy: Geodesy = "wgs84",
    earth_radius_m: float = EARTH_RADIUS_M,
) -> tuple[Item, ...]:
    """Rally points as RALLY items (MAV_CMD_NAV_RALLY_POINT, relative altitude)."""
    out = []
    for k, (n, e) in enumerate(points_m):
        x, y = ned_to_latlon_e7(n, e, origin.triple, geodesy, earth_radius_m)
        out.append(
            Item(
                k,
                FRAME_GLOBAL_RELATIVE_ALT_INT,
                NAV_RALLY_POINT,
                0,
                1,
                0,
                0,
                0,
                0,
                x,
                y,
                altitude_m,
                RALLY,
            )
        )
    return tuple(out)


def vehicle_items(
    m: Mission,
    route: FallbackRoute,
    *,
    home_item: bool = False,
    geodesy: Geodesy = "wgs84",
    earth_radius_m: float = EARTH_RADIUS_M,
) -> dict[int, tuple[Item, ...]]:
    """mission_type -> items for one vehicle: its route, and the fence (the geofence's
    inclusion polygon, then the no-fly zones as exclusions) and rally points when the file
    has them."""
    out = {MISSION: route_items(
        route, m.origin, home_item=home_item, geodesy=geodesy, earth_radius_m=earth_radius_m
    )}  # fmt: skip
    if m.geofence is not None:
        out[FENCE] = fence_items(m.geofence.polygon_m, m.origin, geodesy, earth_radius_m)
    if m.obstacles:
        inclusion = out.get(FENCE, ())
        out[FENCE] = inclusion + exclusion_items(m, len(inclusion), geodesy, earth_radius_m)
    if m.rally:
        out[RALLY] = rally_items(m.rally, m.flight.altitude_m, m.origin, geodesy, earth_radius_m)
    return out
