"""Fallback routes (pure): structure, alliances as the phase machine plans them, frames and
coordinates of the items."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_alliance.core.geodesy import flat_earth_to_ned, geodetic_to_ned
from gcs_alliance.core.phases import FleetSnapshot
from gcs_alliance.core.phases import start as start_mission
from gcs_alliance.mission import Mission
from gcs_alliance.mission.fallback import (
    FENCE,
    MISSION,
    RALLY,
    fallback_routes,
    plan_alliances,
    route_items,
    vehicle_items,
)
from gcs_alliance.mission.plan import mission_plan

from .conftest import small_mission


def with_flight(m: Mission, **changes: object) -> Mission:
    return m.model_copy(update={"flight": m.flight.model_copy(update=changes)})


def test_route_structure() -> None:
    m = small_mission()
    routes = fallback_routes(m)
    assert sorted(routes) == [1, 2, 3, 4, 5]
    for s, r in routes.items():
        kinds = [w.kind for w in r.waypoints]
        assert kinds == ["takeoff", "waypoint", "loiter_time", "waypoint", "land"]
        start = m.vehicle(s).start_m
        assert (r.waypoints[0].north, r.waypoints[0].east) == start
        obj = next(o for o in m.objectives if o.name == r.objective)
        loiter = r.waypoints[2]
        assert (loiter.north, loiter.east) == obj.position_m
        assert loiter.hold_s == obj.task.duration_s and loiter.radius_m == obj.task.orbit_radius_m
        regroup = np.array([r.waypoints[3].north, r.waypoints[3].east])
        assert np.linalg.norm(regroup - m.regroup.position_m) < 100
        last, before = r.waypoints[4], r.waypoints[3]
        assert (last.north, last.east) == (before.north, before.east)
    sizes = sorted(len(set(r.alliance)) for r in routes.values())
    assert sorted({len(r.alliance) for r in routes.values()}) == [2, 3] and len(sizes) == 5
    # distinct regroup slots, vertical separation inside each alliance
    slots = {(r.waypoints[3].north, r.waypoints[3].east) for r in routes.values()}
    assert len(slots) == 5
    for r in routes.values():
        alts = sorted(routes[s].waypoints[1].altitude for s in r.alliance)
        assert np.all(np.diff(alts) >= 10.0)


def test_alliances_match_the_phase_machine_first_partition() -> None:
    """With every objective active at once, the core's own partition on the start positions
    gives the same alliances."""
    m = small_mission()
    now = tuple(o.model_copy(update={"activation_time_s": 0.0}) for o in m.objectives)
    m = m.model_copy(update={"objectives": now})
    n = len(m.fleet)
    snap = FleetSnapshot(
        time=0.0,
        sysids=np.array(m.sysids),
        positions=np.array([v.start_m for v in m.fleet], dtype=float),
        velocities=np.zeros((n, 2)),
        alive=np.ones(n, dtype=bool),
    )
    state, _ = start_mission(mission_plan(m), snap)
    core = {s: a.objective for a in state.alliances for s in a.members}
    assert plan_alliances(m) == core


@pytest.mark.parametrize(("on_done", "command"), [("land", 21), ("rtl", 20), ("hold", 17)])
def test_on_done_is_the_last_item(on_done: str, command: int) -> None:
    m = with_flight(small_mission(), on_done=on_done)
    items = route_items(fallback_routes(m)[2], m.origin)
    assert items[-1].command == command
    assert [it.command for it in items[:4]] == [22, 16, 19, 16]
    assert all(it.frame == 6 for it in items) and [it.seq for it in items] == list(range(5))
    assert items[0].current == 1 and all(it.current == 0 for it in items[1:])


@pytest.mark.parametrize("geodesy", ["wgs84", "flat"])
def test_items_convert_back_to_the_mission_frame(geodesy: str) -> None:
    m = small_mission()
    o = m.origin
    route = fallback_routes(m)[3]
    items = route_items(route, o, geodesy=geodesy)  # type: ignore[arg-type]
    for w, it in zip(route.waypoints, items, strict=True):
        lat, lon = it.x * 1e-7, it.y * 1e-7
        if geodesy == "flat":
            n, e, _ = flat_earth_to_ned(lat, lon, o.alt_m, o.lat_deg, o.lon_deg, o.alt_m, 6_371_000)
        else:
            n, e, _ = geodetic_to_ned(lat, lon, o.alt_m, o.lat_deg, o.lon_deg, o.alt_m)
        assert abs(float(n) - w.north) < 0.02 and abs(float(e) - w.east) < 0.02  # 1e-7 deg
        assert it.z == w.altitude


def test_ardupilot_home_item_and_fence_and_rally() -> None:
    m = small_mission()
    plan = vehicle_items(m, fallback_routes(m)[1], home_item=True)
    mission = plan[MISSION]
    assert mission[0].frame == 0 and mission[0].z == m.origin.alt_m and mission[1].command == 22
    assert [it.seq for it in mission] == list(range(len(mission)))
    fence = plan[FENCE]
    assert m.geofence is not None
    assert len(fence) == len(m.geofence.polygon_m)
    assert all(it.command == 5001 and it.param1 == len(fence) for it in fence)
    assert all(it.mission_type == 1 for it in fence)
    rally = plan[RALLY]
    assert [it.command for it in rally] == [5100, 5100] and rally[0].mission_type == 2
    bare = m.model_copy(update={"geofence": None, "rally": ()})
    assert set(vehicle_items(bare, fallback_routes(bare)[1])) == {MISSION}


def test_routes_are_deterministic() -> None:
    assert fallback_routes(small_mission()) == fallback_routes(small_mission())


def test_anticlockwise_orbit_is_a_negative_loiter_radius() -> None:
    m = small_mission()
    objs = tuple(
        o.model_copy(
            update={"task": o.task.model_copy(update={"orbit_direction": "anticlockwise"})}
        )
        for o in m.objectives
    )
    m = m.model_copy(update={"objectives": objs})
    loiter = route_items(fallback_routes(m)[1], m.origin)[2]
    assert loiter.command == 19 and loiter.param3 == -40.0 and loiter.param1 == 8.0
