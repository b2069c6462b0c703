"""The messages a vehicle streams or answers with, built from its state (sim time stamps).

:data:`BUILDERS` maps each message id the mock can stream (:mod:`sitl_mock.streams` schedules
them) to its builder; :func:`build` answers one (``None``: nothing to say, e.g. no setpoint to
echo). LOCAL_POSITION_NED and ATTITUDE are also packed in bulk by the swarm's fast path
(:mod:`sitl_mock.codec`), with the same fields as here. Also here: the two requests about
telemetry itself, REQUEST_DATA_STREAM (ArduPilot's stream groups) and TIMESYNC.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock.personality import Behaviour
from sitl_mock.physics import Ctrl, attitude
from sitl_mock.streams import DATA_STREAM_GROUPS

if TYPE_CHECKING:
    from sitl_mock.vehicle import Vehicle

M = mavlink
# MAV_SYS_STATUS sensor bits present (and enabled); GPS and pre-arm healthy once ready.
SENSORS_PRESENT: Final[int] = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_GEOFENCE | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY
    | M.MAV_SYS_STATUS_PREARM_CHECK
)  # fmt: skip
SENSOR_GPS: Final[int] = M.MAV_SYS_STATUS_SENSOR_GPS
SENSOR_PREARM: Final[int] = M.MAV_SYS_STATUS_PREARM_CHECK
CAPABILITIES: Final[int] = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)  # fmt: skip
#: How each personality encodes integer parameters (docs/sitl-mock.md, Personalities).
CAP_PARAM_ENCODE_BYTEWISE: Final[int] = M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
CAP_PARAM_ENCODE_C_CAST: Final[int] = M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST

_FLAG_CUSTOM: Final[int] = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_FLAG_ARMED: Final[int] = M.MAV_MODE_FLAG_SAFETY_ARMED
_FLAG_AUTO: Final[int] = M.MAV_MODE_FLAG_AUTO_ENABLED
_FLAG_GUIDED: Final[int] = M.MAV_MODE_FLAG_GUIDED_ENABLED
_FLAG_STABILIZE: Final[int] = M.MAV_MODE_FLAG_STABILIZE_ENABLED
_FLAG_MANUAL: Final[int] = M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
MAVLINK_VERSION = 3
CELLS = 4
_UINT16_UNKNOWN = 65535  # BATTERY_STATUS: cell voltage not present
_INT16_UNKNOWN = 32767  # BATTERY_STATUS: temperature unknown


def landed_state(v: Vehicle) -> int:
    c = int(v.ctx.state.ctrl[v.index])
    if c == Ctrl.GROUND:
        return int(M.MAV_LANDED_STATE_ON_GROUND)
    if c == Ctrl.TAKEOFF:
        return int(M.MAV_LANDED_STATE_TAKEOFF)
    if c == Ctrl.LAND:
        return int(M.MAV_LANDED_STATE_LANDING)
    return int(M.MAV_LANDED_STATE_IN_AIR)


#: ArduCopter's system_status BOOT lasted this long after boot (sim s; STANDBY at 1.83 s).
AP_BOOT_S: Final[float] = 1.8
#: ArduCopter's modes whose horizontal position controller sets GUIDED_ENABLED in base_mode.
_AP_POSITION_MODES: Final[frozenset[str]] = frozenset(
    {"GUIDED", "LOITER", "POSHOLD", "BRAKE", "LAND", "AUTO"}
)


#: ArduPlane's base_mode as recorded: 81 (custom | stabilize | manual input) in MANUAL,
#: 89 (+ guided) in the navigating modes, + 128 when armed.
_PLANE_NAV = frozenset({Behaviour.GUIDED, Behaviour.AUTO, Behaviour.RTL, Behaviour.TAKEOFF})


def _plane_heartbeat(v: Vehicle) -> Any:
    armed = v.armed
    base = _FLAG_CUSTOM | _FLAG_STABILIZE | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if v.mode.behaviour in _PLANE_NAV or v.mode.name in ("LOITER", "CIRCLE"):
        base |= _FLAG_GUIDED
    if armed:
        base |= _FLAG_ARMED
    s = v.ctx.state
    moving = v.airborne and float(np.hypot(s.vel[v.index, 0], s.vel[v.index, 1])) > 1.0
    status = M.MAV_STATE_ACTIVE if armed and moving else M.MAV_STATE_STANDBY
    if v.failsafe:
        status = M.MAV_STATE_CRITICAL
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_FIXED_WING, v.p.autopilot, base, v.mode.custom_mode, status, MAVLINK_VERSION
    )


def heartbeat(v: Vehicle) -> Any:
    if v.p.plane and v.p.name == "ardupilot":
        return _plane_heartbeat(v)
    armed = v.armed
    status = M.MAV_STATE_ACTIVE if armed else M.MAV_STATE_STANDBY
    if (v.battery_fraction() < 0.1 and armed) or v.failsafe:
        status = M.MAV_STATE_CRITICAL  # ArduPilot: while any failsafe is active
    if v.p.name == "ardupilot":
        base, status = _ardupilot_modes(v, status)
    else:
        b = v.mode.behaviour
        base = _FLAG_CUSTOM | (_FLAG_ARMED if armed else 0)
        if b in (Behaviour.GUIDED, Behaviour.AUTO, Behaviour.RTL):
            base |= _FLAG_GUIDED | _FLAG_STABILIZE | _FLAG_AUTO * (b == Behaviour.AUTO)
    return M.MAVLink_heartbeat_message(
        v.p.mav_type(v.init.kind), v.p.autopilot, base, v.mode.custom_mode, status, MAVLINK_VERSION
    )


def _ardupilot_modes(v: Vehicle, status: int) -> tuple[int, int]:
    """base_mode and system_status as ArduCopter 4.7 sent them (docs/mavlink.md, HEARTBEAT):
    custom, stabilize and manual-input bits always, armed, GUIDED_ENABLED while a position
    controller runs (and at boot); BOOT for the first 1.8 s, STANDBY on the ground."""
    boot = v.uptime() < min(AP_BOOT_S, v.ctx.cfg.ready_after_s)
    base = _FLAG_CUSTOM | _FLAG_STABILIZE | _FLAG_MANUAL | (_FLAG_ARMED if v.armed else 0)
    name = v.mode.name
    if boot or name in _AP_POSITION_MODES or (name == "RTL" and v.armed):
        base |= _FLAG_GUIDED
    if boot:
        return base, M.MAV_STATE_BOOT
    if status == M.MAV_STATE_ACTIVE and not v.airborne:
        status = M.MAV_STATE_STANDBY  # armed on the ground: still STANDBY
    return base, status


def sys_status(v: Vehicle) -> Any:
    health = SENSORS_PRESENT
    if not v.ready:
        health &= ~(SENSOR_GPS | SENSOR_PREARM)
    frac = v.battery_fraction()
    mv = int(CELLS * (3500 + 700 * frac))
    current = 1500 if v.armed else 50  # cA
    load = 200  # 20 %
    return M.MAVLink_sys_status_message(
        SENSORS_PRESENT, SENSORS_PRESENT, health, load, mv, current, round(100 * frac),
        0, 0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def battery_status(v: Vehicle) -> Any:
    frac = v.battery_fraction()
    cell = int(3500 + 700 * frac)
    voltages = [cell] * CELLS + [_UINT16_UNKNOWN] * (10 - CELLS)
    cap = v.params.values["battery_capacity"]
    charge = M.MAV_BATTERY_CHARGE_STATE_OK if frac > 0.2 else M.MAV_BATTERY_CHARGE_STATE_CRITICAL
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, _INT16_UNKNOWN, voltages,
        1500 if v.armed else 50, int(cap * (1 - frac)), -1, round(100 * frac), 0, charge,
        [0, 0, 0, 0], 0, 0,
    )  # fmt: skip


def global_position(v: Vehicle) -> tuple[int, int, int]:
    """(lat degE7, lon degE7, alt mm AMSL) of the vehicle now."""
    lat, lon, alt = v.ctx.geo.point_to_global(*(float(x) for x in v.ctx.state.pos[v.index]))
    return round(lat * 1e7), round(lon * 1e7), round(alt * 1000)


def gps_raw_int(v: Vehicle) -> Any:
    s = v.ctx.state
    i = v.index
    lat, lon, alt = global_position(v)
    fix = M.GPS_FIX_TYPE_3D_FIX if v.ready else M.GPS_FIX_TYPE_NO_FIX
    speed = float(np.hypot(s.vel[i, 0], s.vel[i, 1]))
    cog = round(math.degrees(float(s.yaw[i])) % 360 * 100)
    return M.MAVLink_gps_raw_int_message(
        int(v.ctx.now() * 1e6), fix, lat, lon, alt, 80, 120, int(speed * 100), cog,
        12 if v.ready else 3, alt, 500, 800, 200, 0, 0,
    )  # fmt: skip


def global_position_int(v: Vehicle) -> Any:
    s = v.ctx.state
    i = v.index
    lat, lon, alt = global_position(v)
    rel = round((v.home_ned[2] - float(s.pos[i, 2])) * 1000)
    vel = s.vel[i]
    hdg = round(math.degrees(float(s.yaw[i])) % 360 * 100) % 36000
    return M.MAVLink_global_position_int_message(
        v.time_boot_ms(), lat, lon, alt, rel,
        round(vel[0] * 100), round(vel[1] * 100), round(vel[2] * 100), hdg,
    )  # fmt: skip


def local_position_ned(v: Vehicle) -> Any:
    s = v.ctx.state
    i = v.index
    p, vel = s.pos[i], s.vel[i]
    return M.MAVLink_local_position_ned_message(
        v.time_boot_ms(), *(float(x) for x in p), *(float(x) for x in vel)
    )


def _wrap(angle: float) -> float:
    return (float(angle) + math.pi) % (2 * math.pi) - math.pi


def attitude_msg(v: Vehicle) -> Any:
    s = v.ctx.state
    i = v.index
    roll, pitch = attitude(s)
    return M.MAVLink_attitude_message(
        v.time_boot_ms(), float(roll[i]), float(pitch[i]), float(_wrap(s.yaw[i])), 0.0, 0.0,
        float(s.yaw_rate[i]),
    )  # fmt: skip


def attitude_quaternion(v: Vehicle) -> Any:
    s = v.ctx.state
    i = v.index
    half = float(_wrap(s.yaw[i])) / 2
    return M.MAVLink_attitude_quaternion_message(
        v.time_boot_ms(), math.cos(half), 0.0, 0.0, math.sin(half), 0.0, 0.0,
        float(s.yaw_rate[i]), [0.0, 0.0, 0.0, 0.0],
    )  # fmt: skip


def vfr_hud(v: Vehicle) -> Any:
    s = v.ctx.state
    i = v.index
    speed = float(np.hypot(s.vel[i, 0], s.vel[i, 1]))
    hdg = round(math.degrees(float(s.yaw[i]))) % 360
    alt = v.ctx.geo.alt0 - float(s.pos[i, 2])
    throttle = 50 if v.armed else 0
    return M.MAVLink_vfr_hud_message(speed, speed, hdg, throttle, alt, -float(s.vel[i, 2]))


def home_position(v: Vehicle) -> Any:
    lat, lon, alt = v.home_global
    n, e, d = v.home_ned
    return M.MAVLink_home_position_message(
        round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
        n, e, d, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(v.uptime() * 1e6),
    )  # fmt: skip


def gps_global_origin(v: Vehicle) -> Any:
    """The EKF origin: where the vehicle stood when it got its position (its first home)."""
    lat, lon, alt = v.home_global
    return M.MAVLink_gps_global_origin_message(
        round(lat * 1e7), round(lon * 1e7), round(alt * 1000), int(v.uptime() * 1e6)
    )


def timesync(v: Vehicle) -> Any:
    """ArduPilot's own TIMESYNC (tc1 0, ts1 its clock in ns since boot), every 10 s."""
    return M.MAVLink_timesync_message(0, int(v.uptime() * 1e9))


def extended_sys_state(v: Vehicle) -> Any:
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed_state(v))


def system_time(v: Vehicle) -> Any:
    return M.MAVLink_system_time_message(0, v.time_boot_ms())


def mission_current(v: Vehicle) -> Any:
    return v.mission.current_message(v.mission_running)


def guidance_target(v: Vehicle) -> tuple[float, float, float]:
    """NED (m) of what the vehicle flies to or circles: its goto target or its hold point."""
    s = v.ctx.state
    i = v.index
    if int(s.ctrl[i]) in (Ctrl.GOTO, Ctrl.TRACK):
        return float(s.target_pos[i, 0]), float(s.target_pos[i, 1]), float(s.hold_z[i])
    return float(s.hold_xy[i, 0]), float(s.hold_xy[i, 1]), float(s.hold_z[i])


def nav_controller_output(v: Vehicle) -> Any:
    """Bearing and distance to the guidance target, the altitude error (m, deg)."""
    s = v.ctx.state
    i = v.index
    n, e, d = guidance_target(v)
    dn, de = n - float(s.pos[i, 0]), e - float(s.pos[i, 1])
    bearing = round(math.degrees(math.atan2(de, dn))) % 360
    roll, pitch = (math.degrees(float(a[i])) for a in attitude(s))
    return M.MAVLink_nav_controller_output_message(
        roll, pitch, bearing, bearing, min(round(math.hypot(dn, de)), 65535),
        float(s.pos[i, 2]) - d, 0.0, 0.0,
    )  # fmt: skip


def _plane_position_target(v: Vehicle) -> Any:
    """ArduPlane in GUIDED: its guided target (frame GLOBAL, position only, alt AMSL)."""
    if v.mode.behaviour != Behaviour.GUIDED:
        return None
    lat, lon, alt = v.ctx.geo.point_to_global(*guidance_target(v))
    return M.MAVLink_position_target_global_int_message(
        v.time_boot_ms(), M.MAV_FRAME_GLOBAL, 0xFDF8, round(lat * 1e7), round(lon * 1e7), alt,
        0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def position_target(v: Vehicle, want_global: bool) -> Any:
    """The echo of the last accepted setpoint (in GUIDED / OFFBOARD), or None; ArduPlane's
    guided target."""
    if v.p.plane and v.p.name == "ardupilot":
        return _plane_position_target(v) if want_global else None
    sp = v.last_setpoint
    if sp is None or v.mode.behaviour != Behaviour.GUIDED:
        return None
    is_global = sp.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    if is_global != want_global:
        return None
    if is_global:
        return M.MAVLink_position_target_global_int_message(
            v.time_boot_ms(), sp.coordinate_frame, sp.type_mask, sp.lat_int, sp.lon_int,
            sp.alt, sp.vx, sp.vy, sp.vz, sp.afx, sp.afy, sp.afz, sp.yaw, sp.yaw_rate,
        )  # fmt: skip
    return M.MAVLink_position_target_local_ned_message(
        v.time_boot_ms(), sp.coordinate_frame, sp.type_mask, sp.x, sp.y, sp.z,
        sp.vx, sp.vy, sp.vz, sp.afx, sp.afy, sp.afz, sp.yaw, sp.yaw_rate,
    )  # fmt: skip


def fence_status(v: Vehicle) -> Any:
    """ArduPilot: only while FENCE_ENABLE is set (none at all otherwise, even when asked)."""
    if v.p.name != "ardupilot" or not v.params.values["fence_enable"]:
        return None
    return M.MAVLink_fence_status_message(
        int(v.fence_breached),
        v.fence_breach_count,
        v.fence_breach_type * (v.fence_breach_count > 0),
        0,
        1,
    )


def autopilot_version(v: Vehicle) -> Any:
    px4 = v.p.name == "px4"
    caps = CAPABILITIES | (CAP_PARAM_ENCODE_BYTEWISE if px4 else CAP_PARAM_ENCODE_C_CAST)
    # flight_sw_version: major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE_OFFICIAL
    official = M.FIRMWARE_VERSION_TYPE_OFFICIAL
    sw = (1 << 24) | (15 << 16) | official if px4 else (4 << 24) | (7 << 16) | (0 << 8) | official
    vendor, product = 0x1209, 0x5741  # pid.codes test ids
    return M.MAVLink_autopilot_version_message(
        caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, vendor, product, v.key, [0] * 18,
    )  # fmt: skip


#: Message id -> builder of every message the mock can stream or send on request.
BUILDERS: dict[int, Callable[[Vehicle], Any]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    M.MAVLINK_MSG_ID_TIMESYNC: timesync,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    M.MAVLINK_MSG_ID_ATTITUDE: attitude_msg,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    M.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: lambda v: position_target(v, False),
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: lambda v: position_target(v, True),
    M.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    M.MAVLINK_MSG_ID_FENCE_STATUS: fence_status,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: nav_controller_output,
}


def build(v: Vehicle, msgid: int) -> Any:
    """The message ``msgid`` as streamed now, or None (not available / nothing to say)."""
    builder = BUILDERS.get(msgid)
    return None if builder is None else builder(v)


# -- requests about telemetry -------------------------------------------------------------------
def on_timesync(v: Vehicle, msg: Any) -> None:
    if msg.tc1 == 0:  # a request (tc1 0); answer with our clock (sim ns since boot)
        now_ns = int(v.uptime() * 1e9)
        v.send(M.MAVLink_timesync_message(now_ns, msg.ts1))


def on_request_data_stream(v: Vehicle, msg: Any) -> None:
    """ArduPilot's REQUEST_DATA_STREAM: a group of streams (0: all) at a rate, or off."""
    if v.p.name != "ardupilot":
        return
    groups = list(DATA_STREAM_GROUPS) if msg.req_stream_id == 0 else [msg.req_stream_id]
    rate = msg.req_message_rate
    for g in groups:
        for msgid in DATA_STREAM_GROUPS.get(g, ()):
            us = 1e6 / rate if msg.start_stop and rate > 0 else -1.0
            v.ctx.streams.set_interval(v.index, msgid, us, v.ctx.now())
