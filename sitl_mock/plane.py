"""ArduPlane's guidance on the wire, as ArduPlane 4.7 SITL answered it (docs/sitl-mock.md,
"Fixed-wing personalities"; the recordings are tests/data/ardupilot/plane_*.tlog), and PX4
fixed-wing offboard as PX4's source has it (v1.14-v1.16, ``fw_pos_control``; at the end).

- SET_POSITION_TARGET_LOCAL_NED: only frame LOCAL_OFFSET_NED with z is used (a climb or
  descent by -z, ``Change alt to ...``); anything else, velocity included, is ignored without
  an answer and the plane keeps circling.
- SET_POSITION_TARGET_GLOBAL_INT: only the altitude is used; latitude and longitude are
  ignored.
- A guided goto (MISSION_ITEM_INT current = 2) in GUIDED, and MAV_CMD_DO_REPOSITION, fly to
  the point and circle it (at WP_LOITER_RAD, or DO_REPOSITION's param3 radius).
- MAV_CMD_GUIDED_CHANGE_HEADING / _SPEED / _ALTITUDE: acked and flown in GUIDED, FAILED in
  any other mode, DENIED for the values ArduPlane denies. A heading is held for good: there
  is no guided timeout; a mode change or a DO_REPOSITION ends it.
- MAV_CMD_NAV_TAKEOFF is FAILED in every state; TAKEOFF mode takes off to TKOFF_ALT and
  circles a point TKOFF_DIST ahead, staying in TAKEOFF.
- LOITER circles where it starts, RTL climbs to RTL_ALTITUDE and circles home, both holding
  their altitude.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock.personality import Behaviour
from sitl_mock.physics import Ctrl

if TYPE_CHECKING:
    from sitl_mock.vehicle import Vehicle

ACCEPTED: Final[int] = mavlink.MAV_RESULT_ACCEPTED
DENIED: Final[int] = mavlink.MAV_RESULT_DENIED
FAILED: Final[int] = mavlink.MAV_RESULT_FAILED
INFO: Final[int] = mavlink.MAV_SEVERITY_INFO
_Z_IGNORE: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
#: Frames whose altitude is above home (terrain taken as flat at home).
ABOVE_HOME_FRAMES: Final[frozenset[int]] = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
#: Fitted to the recording: CHANGE_HEADING with p3 = 5 m/s^2 turned at ~9 deg/s at 22 m/s,
#: about 0.7 of the coordinated turn rate p3 / v; CHANGE_SPEED with p3 = 1 m/s^2 changed the
#: airspeed at ~0.7 m/s^2.
TURN_FRACTION = 0.7
SPEED_RATE_FRACTION = 0.7
#: CHANGE_ALTITUDE climbed 80.0 -> 85.9 m in 90 s although p3 asked 2 m/s: the mock's target
#: altitude moves at this rate (m/s), as recorded, whatever p3 says.
CHANGE_ALT_RATE = 5.9 / 90.0
#: CHANGE_HEADING's least p3 (m/s^2): ArduPlane 4.7 source, GCS_Mavlink.cpp, MAX(param3, 0.05).
HEADING_ACCEL_FLOOR = 0.05
#: Default airspeed change rate when no CHANGE_SPEED gave one, m/s^2.
NAV_SPEED_RATE = 1.0


def is_arduplane(v: Vehicle) -> bool:
    return v.p.plane and v.p.name == "ardupilot"


def altitude_down(v: Vehicle, alt: float, frame: int) -> float:
    """NED down (m) of an altitude in ``frame`` (above home, or AMSL)."""
    geo = v.ctx.geo
    return -alt if frame in ABOVE_HOME_FRAMES else geo.alt0 - alt


def clear_slews(v: Vehicle) -> None:
    """End the guided heading, speed and altitude slews (a mode change, a DO_REPOSITION)."""
    s = v.ctx.state
    i = v.index
    s.alt_goal[i] = math.nan
    s.speed_rate[i] = NAV_SPEED_RATE
    s.cruise[i] = v.params.values["cruise_speed"]
    v.guided_speed = False


def loiter_at(v: Vehicle, n: float, e: float, d: float, radius: float | None = None) -> None:
    """Fly to (n, e) and circle it at ``radius`` (WP_LOITER_RAD if None; < 0 = CCW)."""
    s = v.ctx.state
    i = v.index
    r = v.params.values["loiter_radius"] if radius is None else radius
    s.loiter_radius[i] = max(abs(r), 1.0)
    s.loiter_ccw[i] = r < 0
    v.goto(n, e, d)


# -- modes --------------------------------------------------------------------------------------
def enter_mode(v: Vehicle) -> None:
    """The flight targets of the mode just entered in the air."""
    s = v.ctx.state
    i = v.index
    clear_slews(v)
    b = v.mode.behaviour
    n, e, d = (float(x) for x in s.pos[i])
    if b == Behaviour.RTL:
        hn, he, _ = v.home_ned
        alt = v.params.values["rtl_alt"]
        radius = v.params.values.get("rtl_radius", 0.0) or None
        loiter_at(v, hn, he, -alt if alt > 0 else d, radius)
        return
    # GUIDED, LOITER, TAKEOFF in the air and the stick modes: circle the position at the switch
    # (ArduPlane's guided target is the current location)
    loiter_at(v, n, e, d)


def start_takeoff(v: Vehicle, alt: float | None = None) -> None:
    """TAKEOFF mode armed on the ground: a run along the heading, climb to ``alt`` (TKOFF_ALT
    / MIS_TAKEOFF_ALT if None), then circle the point TKOFF_DIST ahead (ArduPlane)."""
    s = v.ctx.state
    i = v.index
    alt = v.params.values["takeoff_alt"] if alt is None else alt
    dist = v.params.values.get("takeoff_dist", 0.0)
    yaw = float(s.yaw[i])
    v.start_takeoff(alt)
    s.hold_xy[i] = (s.pos[i, 0] + dist * math.cos(yaw), s.pos[i, 1] + dist * math.sin(yaw))
    s.loiter_radius[i] = abs(v.params.values["loiter_radius"])
    if is_arduplane(v):
        v.statustext("Triggered AUTO. GPS speed = 0.0", INFO)
        heading = math.degrees(yaw) % 360.0
        v.statustext(f"Takeoff to {alt:.0f}m for {dist:.1f}m heading {heading:.1f} deg", INFO)


def on_takeoff_done(v: Vehicle) -> None:
    """Take-off altitude reached: circle the take-off point (ArduPlane stays in TAKEOFF; PX4
    switches to Hold, which circles where it is)."""
    s = v.ctx.state
    i = v.index
    s.ctrl[i] = Ctrl.HOLD
    if not is_arduplane(v):
        s.hold_xy[i] = s.pos[i, :2]


# -- setpoints ----------------------------------------------------------------------------------
def on_setpoint(v: Vehicle, msg: Any, is_global: bool) -> None:
    """ArduPlane's SET_POSITION_TARGET_*: only an altitude is taken, in GUIDED."""
    c = v.counters
    if v.mode.behaviour != Behaviour.GUIDED or msg.type_mask & _Z_IGNORE:
        c["setpoints_ignored"] += 1
        return
    s = v.ctx.state
    i = v.index
    if is_global:
        if not math.isfinite(msg.alt):
            c["setpoints_rejected"] += 1
            return
        s.hold_z[i] = altitude_down(v, float(msg.alt), msg.coordinate_frame)
    else:
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_OFFSET_NED or not math.isfinite(msg.z):
            c["setpoints_ignored"] += 1
            return
        s.hold_z[i] = float(s.pos[i, 2]) + float(msg.z)
        v.statustext(f"Change alt to {v.home_ned[2] - s.hold_z[i]:.1f}", INFO)
    s.alt_goal[i] = math.nan
    c["setpoints_altitude"] += 1


def guided_goto(v: Vehicle, msg: Any) -> None:
    """MISSION_ITEM_INT / MISSION_ITEM with current = 2: MISSION_ACK, and fly there in GUIDED."""
    ok = v.mode.behaviour == Behaviour.GUIDED and v.airborne
    scale = 1e-7 if msg.get_type() == "MISSION_ITEM_INT" else 1.0
    lat, lon, alt = msg.x * scale, msg.y * scale, float(msg.z)
    if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt)):
        ok = False
    if ok:
        n, e, _ = v.ctx.geo.to_ned(lat, lon, v.ctx.geo.alt0)
        loiter_at(v, n, e, altitude_down(v, alt, msg.frame))
    result = mavlink.MAV_MISSION_ACCEPTED if ok else mavlink.MAV_MISSION_ERROR
    v.send(mavlink.MAVLink_mission_ack_message(
        msg.get_srcSystem(), msg.get_srcComponent(), result, msg.mission_type))  # fmt: skip


# -- commands: (vehicle, params, frame) -> MAV_RESULT (sitl_mock/commands.py) ---------------------
def cmd_takeoff(v: Vehicle, p: list[float], frame: int) -> int:
    """ArduPlane refuses NAV_TAKEOFF as a command in every state recorded (FAILED)."""
    return FAILED


def cmd_reposition(v: Vehicle, p: list[float], frame: int) -> int:
    """DO_REPOSITION: p2 bit 0 switches to GUIDED; p3 loiter radius (0: WP_LOITER_RAD), p4
    non-zero: counter-clockwise; p5/p6/p7 the point (NaN keeps the current value)."""
    if not (v.armed and v.airborne):
        return FAILED
    change_mode = math.isfinite(p[1]) and int(p[1]) & 1
    if v.mode.behaviour != Behaviour.GUIDED and not change_mode:
        return FAILED
    s = v.ctx.state
    i = v.index
    n, e, d = (float(x) for x in s.pos[i])
    lat, lon, alt = p[4], p[5], p[6]
    if math.isfinite(lat) and math.isfinite(lon):
        if abs(lat) > 90 or abs(lon) > 180:
            return DENIED
        n, e, _ = v.ctx.geo.to_ned(lat, lon, v.ctx.geo.alt0)
    if math.isfinite(alt):
        d = altitude_down(v, alt, frame)
    if v.mode != v.p.guided_mode:
        v.set_mode(v.p.guided_mode)
    clear_slews(v)
    radius = p[2] if math.isfinite(p[2]) and p[2] > 0 else None
    if radius is not None and math.isfinite(p[3]) and p[3] != 0:
        radius = -radius
    loiter_at(v, n, e, d, radius)
    return ACCEPTED


def _guided(v: Vehicle) -> bool:
    return v.mode.behaviour == Behaviour.GUIDED and v.armed and v.airborne


def cmd_guided_change_heading(v: Vehicle, p: list[float], frame: int) -> int:
    """p1 heading type (0 course over ground, 1 heading, 2 default), p2 deg in [0, 360), p3
    lateral acceleration m/s^2 the turn may use, at least :data:`HEADING_ACCEL_FLOOR` (ArduPlane
    takes ``MAX(param3, 0.05)``: a p3 of 0 or NaN turns at 0.05 m/s^2, not at once)."""
    if not _guided(v):
        return FAILED
    if not (math.isfinite(p[0]) and int(p[0]) in (0, 1, 2) and p[0] == int(p[0])):
        return DENIED
    if not (math.isfinite(p[1]) and 0.0 <= p[1] < 360.0):
        return DENIED
    s = v.ctx.state
    i = v.index
    accel = p[2] if math.isfinite(p[2]) and p[2] > HEADING_ACCEL_FLOOR else HEADING_ACCEL_FLOOR
    s.course_cmd[i] = math.radians(p[1])
    s.turn_accel[i] = TURN_FRACTION * accel
    s.ctrl[i] = Ctrl.HEADING
    v.ctx.wp_active[i] = False
    return ACCEPTED


def cmd_guided_change_speed(v: Vehicle, p: list[float], frame: int) -> int:
    """p1 speed type (0 airspeed; ground speed is DENIED), p2 m/s, p3 m/s^2."""
    if not _guided(v):
        return FAILED
    if not (math.isfinite(p[0]) and int(p[0]) == 0) or not (math.isfinite(p[1]) and p[1] > 0):
        return DENIED
    s = v.ctx.state
    i = v.index
    rate = p[2] if math.isfinite(p[2]) and p[2] > 0 else NAV_SPEED_RATE
    s.cruise[i] = min(max(p[1], s.v_min[i]), s.v_max[i])
    s.speed_rate[i] = SPEED_RATE_FRACTION * rate
    v.guided_speed = True
    return ACCEPTED


def cmd_guided_change_altitude(v: Vehicle, p: list[float], frame: int) -> int:
    """p7 (COMMAND_INT z) the altitude in ``frame`` (COMMAND_LONG: above home); 0 is DENIED."""
    if not _guided(v):
        return FAILED
    alt = p[6]
    if not math.isfinite(alt) or alt == 0.0:
        return DENIED
    s = v.ctx.state
    i = v.index
    frame_used = frame if frame >= 0 else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    s.alt_goal[i] = altitude_down(v, alt, frame_used)
    s.alt_slew[i] = CHANGE_ALT_RATE
    return ACCEPTED


def cmd_change_speed(v: Vehicle, p: list[float], frame: int) -> int:
    """DO_CHANGE_SPEED p1 0/1 airspeed, p2 m/s: acked; a guided speed slew in force wins."""
    speed = p[1]
    if not math.isfinite(speed) or speed <= 0:
        return DENIED
    v.statustext(f"Set airspeed {speed:.0f} m/s", INFO)
    if not v.guided_speed:
        s = v.ctx.state
        s.cruise[v.index] = min(max(speed, s.v_min[v.index]), s.v_max[v.index])
    return ACCEPTED


# -- PX4 fixed wing ------------------------------------------------------------------------------
#: PX4 slews its airspeed setpoint at ASPD_SP_SLEW_RATE, 1 m/s^2 (FixedwingPositionControl.hpp)
PX4_AIRSPEED_SLEW = 1.0


def px4_offboard_position(v: Vehicle, n: float, e: float, d: float) -> None:
    """A PX4 fixed wing's offboard position setpoint: flown straight at, with no loiter circle.
    PX4 rebuilds its setpoint from every offboard one as a plain position (SETPOINT_TYPE_POSITION)
    with no previous waypoint and no cruising speed, and its guidance flies the line from where
    the aircraft is to the point; one that is reached is overflown and flown back to (the
    "flower-like pattern" of PX4's offboard documentation; the mock's pursuit, turning at its
    bank limit, ends up circling the point at its tightest turn, ~19 m at 15 m/s). The
    airspeed is FW_AIRSPD_TRIM: a DO_CHANGE_SPEED lasts only until the next setpoint
    (:func:`cmd_px4_change_speed`). Not modelled: the loiter PX4 falls into within its
    acceptance radius while the altitude is more than NAV_FW_ALT_RAD off, and the path tangent
    of a position with a velocity."""
    s = v.ctx.state
    i = v.index
    v.goto(n, e, d)
    s.fly_through[i] = True
    s.cruise[i] = min(max(v.params.values["cruise_speed"], s.v_min[i]), s.v_max[i])
    s.speed_rate[i] = PX4_AIRSPEED_SLEW


def cmd_px4_change_speed(v: Vehicle, p: list[float], frame: int) -> int:
    """PX4's DO_CHANGE_SPEED on a fixed wing (p1 0/1 airspeed, p2 m/s): acked by its navigator
    whatever the mode; flown in the modes the navigator drives (Hold, Mission, Return: until
    the next mode change, in the mock). In OFFBOARD it is not flown: the position controller
    takes it, and the next offboard setpoint (10 Hz) replaces it by FW_AIRSPD_TRIM."""
    speed = p[1]
    if not math.isfinite(speed) or speed <= 0:
        return DENIED
    if v.mode.behaviour != Behaviour.GUIDED:
        s = v.ctx.state
        s.cruise[v.index] = min(max(speed, s.v_min[v.index]), s.v_max[v.index])
        v.guided_speed = True
    return ACCEPTED


PX4_PLANE_COMMANDS: Final[dict[int, Callable[[Vehicle, list[float], int], int]]] = {
    mavlink.MAV_CMD_DO_CHANGE_SPEED: cmd_px4_change_speed,
}

PLANE_COMMANDS: Final[dict[int, Callable[[Vehicle, list[float], int], int]]] = {
    mavlink.MAV_CMD_NAV_TAKEOFF: cmd_takeoff,
    mavlink.MAV_CMD_DO_REPOSITION: cmd_reposition,
    mavlink.MAV_CMD_DO_CHANGE_SPEED: cmd_change_speed,
    mavlink.MAV_CMD_GUIDED_CHANGE_SPEED: cmd_guided_change_speed,
    mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE: cmd_guided_change_altitude,
    mavlink.MAV_CMD_GUIDED_CHANGE_HEADING: cmd_guided_change_heading,
}
