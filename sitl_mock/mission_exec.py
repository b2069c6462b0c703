"""Flying the uploaded mission (AUTO / MISSION), and the return-to-launch.

The mission protocol itself (upload, download, clear, set current) is the vehicle's
:class:`~sitl_mock.missions.MissionServer`; this module flies what it stores. Items flown:
NAV_WAYPOINT (param1 hold s, param2 radius), NAV_TAKEOFF, NAV_LAND (here or at a location),
NAV_RTL, NAV_LOITER_UNLIM and NAV_LOITER_TIME; any other item is skipped. An item is flown by
setting a watched GOTO target; the swarm's step reports its arrival (:func:`on_target_reached`),
which holds, loiters or advances to the next item, each reached item announced with
MISSION_ITEM_REACHED. Armed on the ground in AUTO without a takeoff item: an implicit takeoff.
RTL climbs to RTL_ALT (or stays higher), flies home and lands (a fixed-wing loiters there).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import missions as ms
from sitl_mock import plane
from sitl_mock.physics import Ctrl

if TYPE_CHECKING:
    from sitl_mock.vehicle import Vehicle

#: Item frames whose altitude is relative to home (terrain is taken as flat at home).
_ABOVE_HOME_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)


def on_mission(v: Vehicle, msg: Any) -> None:
    """Any mission-protocol message: the server answers; a new current item is flown. On
    ArduPlane an item with current = 2 is a guided goto (sitl_mock/plane.py)."""
    if (
        v.p.plane
        and v.p.name == "ardupilot"
        and msg.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM")
        and msg.current == 2
    ):
        plane.guided_goto(v, msg)
        return
    before = v.mission.current
    for out in v.mission.handle(msg, v.ctx.wall()):
        v.send(out)
    if v.mission_running and v.mission.current != before:
        fly_current_item(v)


def mission_changed(v: Vehicle, mission_type: int) -> None:
    """The server replaced or cleared a mission: stop flying the old one."""
    if mission_type == mavlink.MAV_MISSION_TYPE_MISSION and v.mission_running:
        v.mission_running = False
        v.hold_here()


def start_mission(v: Vehicle) -> None:
    items = v.mission.missions[0]
    if v.mission.current < v.p.mission_starts_at:
        v.mission.current = min(v.p.mission_starts_at, max(len(items) - 1, 0))
    v.mission_running = True
    fly_current_item(v)


def fly_current_item(v: Vehicle) -> None:
    """Start flying the current mission item (skipping the ones the mock does not fly)."""
    items = v.mission.missions[0]
    s = v.ctx.state
    i = v.index
    while v.mission.current < len(items):
        item = items[v.mission.current]
        if item.command in ms.NAV_COMMANDS:
            break
        v.mission.current += 1  # DO_* and CONDITION_* items: nothing to fly
    else:
        v.mission_running = False
        v.hold_here()
        return
    v.send(v.mission.current_message(True))
    n, e, d = item_ned(v, item)
    v.loiter_until = math.inf
    if item.command == ms.NAV_TAKEOFF:
        if not v.airborne:
            v.start_takeoff(max(-d, 1.0))
            return
        v.goto(float(s.pos[i, 0]), float(s.pos[i, 1]), d, watch=True)
        return
    if not v.airborne:
        v.start_takeoff(max(-d, v.params.values["takeoff_alt"]))  # implicit takeoff
        return
    if item.command == ms.NAV_LAND:
        if math.isfinite(n) and (item.x or item.y):
            v.rtl_phase = "land_at"
            v.goto(n, e, float(s.pos[i, 2]), watch=True)
        else:
            v.land_here()
        return
    if item.command == ms.NAV_RTL:
        start_rtl(v)
        return
    v.goto(n, e, d, watch=True)
    r = item.param2 if item.command == ms.NAV_WAYPOINT and item.param2 > 0 else None
    v.ctx.wp_radius[i] = r if r is not None else v.params.values["wp_radius"]


def item_ned(v: Vehicle, item: ms.MissionItem) -> tuple[float, float, float]:
    """Where an item is, in the mission frame (no lat/lon or altitude 0: where the vehicle is)."""
    s = v.ctx.state
    i = v.index
    geo = v.ctx.geo
    if item.frame in ms.LOCAL_FRAMES:
        return item.x * 1e-4, item.y * 1e-4, -item.z
    if item.frame in ms.GLOBAL_FRAMES and (item.x or item.y):
        n, e, _ = geo.to_ned(item.x * 1e-7, item.y * 1e-7, geo.alt0)
    else:
        n, e = float(s.pos[i, 0]), float(s.pos[i, 1])
    above_home = item.frame in _ABOVE_HOME_FRAMES
    d = v.home_ned[2] - item.z if above_home else geo.alt0 - item.z
    if item.z == 0 and item.command not in (ms.NAV_LAND, ms.NAV_TAKEOFF):
        d = float(s.pos[i, 2])  # altitude 0: keep the current altitude
    return n, e, d


def on_target_reached(v: Vehicle) -> None:
    """The watched mission/RTL target is within its radius."""
    s = v.ctx.state
    i = v.index
    v.ctx.wp_active[i] = False
    if v.rtl_phase == "return":
        v.rtl_phase = ""
        s.ctrl[i] = Ctrl.HOLD if s.fixed_wing[i] else Ctrl.LAND
        s.hold_xy[i] = v.home_ned[:2]
        return
    if v.rtl_phase == "land_at":
        v.rtl_phase = ""
        v.land_here()
        return
    if not v.mission_running:
        return
    items = v.mission.missions[0]
    seq = v.mission.current
    item = items[seq]
    if item.command == ms.NAV_LOITER_UNLIM:
        v.send(mavlink.MAVLink_mission_item_reached_message(seq))
        _loiter_at_target(v)
        return
    if item.command == ms.NAV_LOITER_TIME and math.isinf(v.loiter_until):
        _loiter_at_target(v)
        v.loiter_until = v.ctx.now() + max(item.param1, 0.0)
        return
    hold = item.param1 if item.command == ms.NAV_WAYPOINT else 0.0
    if hold > 0 and math.isinf(v.loiter_until):
        _loiter_at_target(v)
        v.loiter_until = v.ctx.now() + hold
        return
    advance_mission(v)


def _loiter_at_target(v: Vehicle) -> None:
    s = v.ctx.state
    i = v.index
    s.ctrl[i] = Ctrl.HOLD
    s.hold_xy[i] = s.target_pos[i, :2]
    s.hold_z[i] = s.target_pos[i, 2]


def advance_mission(v: Vehicle) -> None:
    """The current item is done: announce it and fly the next (or hold after the last)."""
    seq = v.mission.current
    v.loiter_until = math.inf
    v.send(mavlink.MAVLink_mission_item_reached_message(seq))
    v.counters["mission_items_reached"] += 1
    if seq + 1 >= len(v.mission.missions[0]):
        v.mission_running = False
        v.hold_here()
        v.send(v.mission.current_message(False))
        return
    v.mission.current = seq + 1
    fly_current_item(v)


def start_rtl(v: Vehicle) -> None:
    s = v.ctx.state
    i = v.index
    alt = max(v.params.values["rtl_alt"], -float(s.pos[i, 2]))
    v.rtl_phase = "return"
    v.goto(v.home_ned[0], v.home_ned[1], -alt, watch=True)
    v.ctx.wp_radius[i] = max(v.params.values["wp_radius"], 2.0)


def on_takeoff_done(v: Vehicle) -> None:
    """Airborne in a mission: a NAV_TAKEOFF item is done, any other is flown now."""
    seq = v.mission.current
    items = v.mission.missions[0]
    if seq < len(items) and items[seq].command == ms.NAV_TAKEOFF:
        advance_mission(v)
    else:
        fly_current_item(v)


def on_touchdown(v: Vehicle) -> None:
    """Landed (and disarmed) in a mission: a NAV_LAND item is done when the vehicle is down."""
    seq = v.mission.current
    v.send(mavlink.MAVLink_mission_item_reached_message(seq))
    v.counters["mission_items_reached"] += 1
    v.send(v.mission.current_message(False))
