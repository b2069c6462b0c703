"""Failsafes, checked at a few Hz of sim time while the vehicle is armed and in flight.

- **GCS loss** (off by default): once a GCS HEARTBEAT (type GCS) was seen, no message from that
  GCS for FS_GCS_TIMEOUT / COM_DL_LOSS_T sim seconds switches to the mode the action parameter
  names (:func:`gcs_failsafe_mode`). PX4: any message counts as contact, and contact regained
  for a second re-arms it. ArduPilot (as recorded): only HEARTBEAT from MAV_GCS_SYSID counts;
  STATUSTEXT "GCS Failsafe", system_status CRITICAL while it lasts, "GCS Failsafe Cleared" at
  the first heartbeat back, the mode staying RTL.
- **Fence**: with FENCE_ENABLE (PX4: GF_ACTION) set, leaving the uploaded fence (inclusion and
  exclusion polygons and circles) or climbing above FENCE_ALT_MAX triggers the fence action,
  once (PX4). ArduPilot as recorded: FENCE_TYPE picks max alt (1), the FENCE_RADIUS circle about
  home (2) and the uploaded polygons and circles (4); "<kind> fence breached" + "Manual recovery
  started", and the breach clears back inside (no avoidance stop short of the boundary).
- **Battery**: an empty battery forces LAND.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import missions as ms
from sitl_mock.geo import FlatEarth
from sitl_mock.personality import Behaviour, CopterMode, Mode, Personality

if TYPE_CHECKING:
    from sitl_mock.vehicle import Vehicle

MAV_TYPE_GCS: Final[int] = mavlink.MAV_TYPE_GCS
MAV_SEVERITY_CRITICAL: Final[int] = mavlink.MAV_SEVERITY_CRITICAL
MAV_SEVERITY_WARNING: Final[int] = mavlink.MAV_SEVERITY_WARNING
MAV_SEVERITY_NOTICE: Final[int] = mavlink.MAV_SEVERITY_NOTICE
_POLYGON_INCLUSION: Final[int] = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
_POLYGON_EXCLUSION: Final[int] = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
_CIRCLE_INCLUSION: Final[int] = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
_CIRCLE_EXCLUSION: Final[int] = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION


# -- GCS contact --------------------------------------------------------------------------------
def on_heartbeat(v: Vehicle, msg: Any) -> None:
    if msg.type != MAV_TYPE_GCS:
        return
    if v.p.name == "ardupilot" and msg.get_srcSystem() != int(v.params.values["gcs_sysid"]):
        return  # ArduPilot hears only MAV_GCS_SYSID
    v.gcs_peers.add((msg.get_srcSystem(), msg.get_srcComponent()))
    v.gcs_last_contact = v.ctx.now()
    if v.p.name == "ardupilot" and v.failsafe == "gcs":
        v.failsafe = ""  # the mode stays what the failsafe chose
        v.statustext("GCS Failsafe Cleared", MAV_SEVERITY_WARNING)


def note_contact(v: Vehicle, msg: Any) -> None:
    """PX4: any message from a known GCS is contact. ArduPilot: only its HEARTBEAT (and RC
    override) from MAV_GCS_SYSID reset the failsafe timer (recorded: PARAM_REQUEST_READ at 2 Hz
    did not)."""
    if v.p.name == "ardupilot":
        if msg.get_type() in ("RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL") and (
            msg.get_srcSystem() == int(v.params.values["gcs_sysid"]) and v.gcs_peers
        ):
            v.gcs_last_contact = v.ctx.now()
        return
    peer = (msg.get_srcSystem(), msg.get_srcComponent())
    if peer in v.gcs_peers:
        v.gcs_last_contact = v.ctx.now()


# -- the checks ---------------------------------------------------------------------------------
def check(v: Vehicle, now: float) -> None:
    """Every failsafe, in flight (the caller checks armed and airborne)."""
    _check_gcs_failsafe(v, now)
    _check_fence(v)
    if v.battery_fraction() <= 0.0 and v.mode.behaviour != Behaviour.LAND:
        v.statustext("Battery failsafe: LAND", MAV_SEVERITY_CRITICAL)
        v.set_mode(v.p.land_mode)


def _check_gcs_failsafe(v: Vehicle, now: float) -> None:
    action = int(v.params.values["gcs_failsafe"])
    if action == 0 or not v.gcs_peers or v.failsafe == "gcs":
        if v.failsafe == "gcs" and now - v.gcs_last_contact < 1.0:
            v.failsafe = ""  # contact regained: the failsafe may fire again later
        return
    if now - v.gcs_last_contact < v.params.values["gcs_timeout"]:
        return
    v.failsafe = "gcs"
    v.counters["gcs_failsafes"] += 1
    mode = gcs_failsafe_mode(v, action)
    if v.p.name == "ardupilot":
        v.statustext("GCS Failsafe", MAV_SEVERITY_WARNING)
    else:
        v.statustext(f"GCS Failsafe: {mode.name}", MAV_SEVERITY_CRITICAL)
    if mode.behaviour == Behaviour.AUTO and len(v.mission.missions[0]) > v.p.mission_starts_at:
        v.set_mode(mode)
    elif mode.behaviour == Behaviour.AUTO:
        v.set_mode(v.p.rtl_mode)
    else:
        v.set_mode(mode)


def _brake(p: Personality) -> Mode:
    """ArduCopter's BRAKE; ArduPlane has none (a plane cannot stop): RTL."""
    return p.rtl_mode if p.plane else CopterMode.BRAKE


def gcs_failsafe_mode(v: Vehicle, action: int) -> Mode:
    """ArduCopter FS_GCS_ENABLE: 1 RTL, 2 continue mission (AUTO), 5 LAND, 7 BRAKE;
    PX4 NAV_DLL_ACT: 1 Hold, 2 RTL, 3 Land, 4 Mission (a mock extension)."""
    p = v.p
    table: dict[int, Mode]
    if p.plane and p.name == "ardupilot":  # ArduPlane FS_LONG_ACTN 0/1 out of AUTO: RTL
        return p.rtl_mode
    if p.name == "ardupilot":
        table = {1: p.rtl_mode, 2: p.auto_mode, 3: p.rtl_mode, 4: p.rtl_mode, 5: p.land_mode,
                 6: p.rtl_mode, 7: CopterMode.BRAKE}  # fmt: skip
    else:
        table = {1: p.hold_mode, 2: p.rtl_mode, 3: p.land_mode, 4: p.auto_mode}
    return table.get(action, p.rtl_mode)


def _check_fence(v: Vehicle) -> None:
    if v.p.name == "ardupilot":
        _check_ardupilot_fence(v)
        return
    _check_px4_fence(v)


def _check_px4_fence(v: Vehicle) -> None:
    """PX4's geofence (docs.px4.io, "Geofence" and the GF_* parameter reference): GF_ACTION
    0 none, 1 warning (the default), 2 Hold, 3 Return, 4 Terminate, 5 Land; the uploaded fence
    items, GF_MAX_HOR_DIST (m from home, 0 off) and GF_MAX_VER_DIST (m above home, 0 off)."""
    values = v.params.values
    action = int(values["fence_enable"])  # GF_ACTION both enables the fence and names the action
    if not action or v.fence_breached:
        return
    pos = v.ctx.state.pos[v.index]
    n, e = float(pos[0]), float(pos[1])
    alt_max, radius = values["fence_alt_max"], values["fence_radius"]
    hn, he, hd = v.home_ned
    breach = alt_max > 0 and hd - float(pos[2]) > alt_max
    breach = breach or (radius > 0 and math.hypot(n - hn, e - he) > radius)
    breach = breach or not inside_fence(v.mission.missions[1], v.ctx.geo, n, e)
    if not breach:
        return
    v.fence_breached = True
    v.counters["fence_breaches"] += 1
    p = v.p
    v.statustext("Geofence violated", MAV_SEVERITY_CRITICAL)
    if action == 4:  # flight termination: motors off
        v.disarm(crash=v.airborne)
        return
    mode = {2: p.hold_mode, 3: p.rtl_mode, 5: p.land_mode}.get(action)
    if mode is not None:
        v.set_mode(mode)


#: FENCE_TYPE bits and what ArduCopter says on a breach (severity 5, then "Manual recovery
#: started"); FENCE_STATUS breach_type: 2 max alt, 3 boundary
FENCE_ALT_MAX_BIT, FENCE_CIRCLE_BIT, FENCE_POLYGON_BIT = 1, 2, 4
_BREACH_TEXT = {
    FENCE_ALT_MAX_BIT: "Max Alt fence breached",
    FENCE_CIRCLE_BIT: "Circle fence breached",
    FENCE_POLYGON_BIT: "Polygon fence breached",
}


def ardupilot_fence_breaches(v: Vehicle) -> int:
    """The FENCE_TYPE bits breached now (0: inside every enabled fence)."""
    values = v.params.values
    kinds = int(values["fence_type"])
    s = v.ctx.state
    n, e, d = (float(x) for x in s.pos[v.index])
    out = 0
    if kinds & FENCE_ALT_MAX_BIT and -d > values["fence_alt_max"]:
        out |= FENCE_ALT_MAX_BIT
    hn, he, _ = v.home_ned
    if kinds & FENCE_CIRCLE_BIT and math.hypot(n - hn, e - he) > values["fence_radius"]:
        out |= FENCE_CIRCLE_BIT
    if kinds & FENCE_POLYGON_BIT and not inside_fence(v.mission.missions[1], v.ctx.geo, n, e):
        out |= FENCE_POLYGON_BIT
    return out


def _check_ardupilot_fence(v: Vehicle) -> None:
    """ArduCopter (Scenario 4): a new breach says which fence, then switches to FENCE_ACTION's
    mode; back inside every fence the breach clears, so a later one fires again."""
    values = v.params.values
    breaches = ardupilot_fence_breaches(v) if values["fence_enable"] else 0
    if not breaches:
        v.fence_breached = False
        return
    v.fence_breach_type = 2 if breaches == FENCE_ALT_MAX_BIT else 3
    if v.fence_breached:
        return
    v.fence_breached = True
    v.fence_breach_count += 1
    v.counters["fence_breaches"] += 1
    for bit, text in _BREACH_TEXT.items():
        if breaches & bit:
            v.statustext(text, MAV_SEVERITY_NOTICE)
    action = int(values["fence_action"])  # 0 report only, 2 LAND, 4 BRAKE, else RTL
    mode = {0: None, 2: v.p.land_mode, 4: _brake(v.p)}.get(action, v.p.rtl_mode)
    if mode is not None:
        v.statustext("Manual recovery started", MAV_SEVERITY_NOTICE)
        v.set_mode(mode)


# -- fence geometry -----------------------------------------------------------------------------
def inside_fence(items: list[ms.MissionItem], geo: FlatEarth, n: float, e: float) -> bool:
    """Inside every inclusion polygon and circle; outside every exclusion polygon and circle."""
    polygons: list[tuple[bool, list[tuple[float, float]]]] = []
    k = 0
    while k < len(items):
        it = items[k]
        if it.command in (_POLYGON_INCLUSION, _POLYGON_EXCLUSION):
            count = max(int(it.param1), 1)
            verts = [geo.to_ned(q.x * 1e-7, q.y * 1e-7, geo.alt0)[:2] for q in items[k : k + count]]
            polygons.append((it.command == _POLYGON_INCLUSION, verts))
            k += count
            continue
        if it.command in (_CIRCLE_INCLUSION, _CIRCLE_EXCLUSION):
            cn, ce, _ = geo.to_ned(it.x * 1e-7, it.y * 1e-7, geo.alt0)
            inside = math.hypot(n - cn, e - ce) <= it.param1
            if inside != (it.command == _CIRCLE_INCLUSION):
                return False
        k += 1
    return all(point_in_polygon(n, e, verts) == inclusion for inclusion, verts in polygons)


def point_in_polygon(x: float, y: float, verts: list[tuple[float, float]]) -> bool:
    inside = False
    j = len(verts) - 1
    for i in range(len(verts)):
        xi, yi = verts[i]
        xj, yj = verts[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi + 1e-300) + xi:
            inside = not inside
        j = i
    return inside
