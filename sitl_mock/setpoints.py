"""Setpoints: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT into flight targets, and their timeout.

A setpoint is validated (frame, force bit, NaN or absurd values: ``setpoints_rejected``), then
followed only in the personality's guided mode (GUIDED / OFFBOARD; else
``setpoints_ignored_mode``, though PX4 keeps it for the switch to OFFBOARD). The type mask
picks the controller (docs/sitl-mock.md, Vehicle model): position + velocity track a moving
target, position alone flies there, velocity or acceleration alone are followed as such; the
altitude is held at z unless a climb rate is given. Without a new setpoint for the timeout
(GUID_TIMEOUT / COM_OF_LOSS_T) ArduCopter brakes and holds, PX4 leaves OFFBOARD for HOLD.

This is the mock's hot path (10,000 setpoints a second at 1000 vehicles): plain float
arithmetic, one row write per state array, enum values bound to module constants.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import plane
from sitl_mock.personality import Behaviour
from sitl_mock.physics import Ctrl

if TYPE_CHECKING:
    from sitl_mock.vehicle import Vehicle

#: Setpoints beyond these are absurd and refused (m, m/s, m/s^2).
ABSURD_POS_M, ABSURD_VEL_MPS, ABSURD_ACC_MPS2 = 1e6, 500.0, 100.0

MAV_FRAME_LOCAL_OFFSET_NED: Final[int] = mavlink.MAV_FRAME_LOCAL_OFFSET_NED
MAV_FRAME_BODY_NED: Final[int] = mavlink.MAV_FRAME_BODY_NED
MAV_FRAME_BODY_OFFSET_NED: Final[int] = mavlink.MAV_FRAME_BODY_OFFSET_NED
GLOBAL_SETPOINT_FRAMES: Final[frozenset[int]] = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
#: Global frames whose altitude is above home (terrain is taken as flat at home).
_ABOVE_HOME_FRAMES: Final[frozenset[int]] = frozenset(
    {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
)

# POSITION_TARGET_TYPEMASK bits (set = ignore that field).
_X: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
_Y: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
_Z: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
_VX: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
_VY: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
_VZ: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
_AX: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
_AY: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
_AZ: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
_FORCE: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET
_YAW: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
_POS_XY: Final[int] = _X | _Y
_VEL_XY: Final[int] = _VX | _VY
_ACC_XY: Final[int] = _AX | _AY
_ALL_XYZ: Final[int] = _X | _Y | _Z | _VX | _VY | _VZ | _AX | _AY | _AZ
assert tuple(_X << k for k in range(9)) == (_X, _Y, _Z, _VX, _VY, _VZ, _AX, _AY, _AZ)

#: Enum members as plain values for the setpoint path (an enum class attribute lookup costs
#: about a microsecond, and this path runs 10,000 times a second at 1000 vehicles).
_TAKEOFF, _VELOCITY, _ACCEL, _GOTO, _TRACK = (
    int(c) for c in (Ctrl.TAKEOFF, Ctrl.VELOCITY, Ctrl.ACCEL, Ctrl.GOTO, Ctrl.TRACK)
)
_GUIDED = Behaviour.GUIDED


def _yaw_rotate(yaw: float, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """A body-frame vector in the local NED frame (rotation by ``yaw`` about down)."""
    c, sn = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - sn * v[1], sn * v[0] + c * v[1], v[2])


def _add(a: list[float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def on_set_position_target_local_ned(v: Vehicle, msg: Any) -> None:
    _on_setpoint(v, msg, is_global=False)


def on_set_position_target_global_int(v: Vehicle, msg: Any) -> None:
    _on_setpoint(v, msg, is_global=True)


def _on_setpoint(v: Vehicle, msg: Any, is_global: bool) -> None:
    c = v.counters
    if v.p.plane and v.p.name == "ardupilot":
        plane.on_setpoint(v, msg, is_global)  # ArduPlane: an altitude at most
        return
    if not setpoint_valid(v, msg, is_global):
        c["setpoints_rejected"] += 1
        return
    v.last_setpoint_t = v.ctx.now()
    if v.mode.behaviour != _GUIDED:
        if v.p.leaves_guided_on_timeout:
            v.last_setpoint = msg  # PX4 keeps it for the switch to OFFBOARD
        c["setpoints_ignored_mode"] += 1
        return
    c["setpoints_accepted"] += 1
    apply_setpoint(v, msg)


def setpoint_valid(v: Vehicle, msg: Any, is_global: bool) -> bool:
    """Frame accepted, no refused force bit, every used field finite and not absurd."""
    mask = msg.type_mask
    frame = msg.coordinate_frame
    if is_global:
        if frame not in GLOBAL_SETPOINT_FRAMES:
            return False
    elif frame not in v.p.accepts_setpoint_frames:
        return False
    if mask & _FORCE and v.p.rejects_force_bit:
        return False
    if is_global:
        pos_vals = [msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt]
        if not (mask & _X) and not (-90 <= pos_vals[0] <= 90 and -180 <= pos_vals[1] <= 180):
            return False
    else:
        pos_vals = [msg.x, msg.y, msg.z]
    vel_vals = [msg.vx, msg.vy, msg.vz]
    acc_vals = [msg.afx, msg.afy, msg.afz]
    for kind, (vals, limit) in enumerate(
        ((pos_vals, ABSURD_POS_M), (vel_vals, ABSURD_VEL_MPS), (acc_vals, ABSURD_ACC_MPS2))
    ):
        for k, value in enumerate(vals):
            if mask & (_X << (3 * kind + k)):  # the x..az ignore bits are consecutive
                continue
            if not math.isfinite(value):
                return False
            if (not is_global or kind > 0) and abs(value) > limit:
                return False
    if not (mask & _YAW) and not math.isfinite(msg.yaw):
        return False
    ignored_all = (mask & _ALL_XYZ) == _ALL_XYZ
    return not (ignored_all and mask & _YAW)  # nothing to follow at all


def apply_setpoint(v: Vehicle, msg: Any) -> None:
    """Turn an (already validated) setpoint into flight targets.

    Plain float arithmetic, one row write per state array: at 1000 vehicles and 10 Hz this
    runs 10,000 times a second (numpy temporaries for 3-vectors cost ~3x as much).
    """
    s = v.ctx.state
    i = v.index
    mask = msg.type_mask
    is_global = msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    frame = msg.coordinate_frame
    use_pos_xy = not (mask & _POS_XY)
    use_pos_z = not (mask & _Z)
    use_vel_xy = not (mask & _VEL_XY)
    use_vz = not (mask & _VZ)
    use_acc_xy = not (mask & _ACC_XY)
    if is_global:
        geo = v.ctx.geo
        tn, te, _ = geo.to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, geo.alt0)
        td = -msg.alt if frame in _ABOVE_HOME_FRAMES else geo.alt0 - msg.alt
        target = (tn, te, td)
    else:
        target = (msg.x, msg.y, msg.z)
    vel = (msg.vx, msg.vy, msg.vz)
    acc = (msg.afx, msg.afy, msg.afz)
    if not is_global and frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
        yaw = float(s.yaw[i])
        vel, acc = _yaw_rotate(yaw, vel), _yaw_rotate(yaw, acc)
        if frame == MAV_FRAME_BODY_OFFSET_NED:
            target = _add(s.pos[i].tolist(), _yaw_rotate(yaw, target))
    elif not is_global and frame == MAV_FRAME_LOCAL_OFFSET_NED:
        target = _add(s.pos[i].tolist(), target)
    v.last_setpoint = msg
    v.ctx.wp_active[i] = False
    v.ctx.sp_deadline[i] = v.ctx.now() + v.params.values["setpoint_timeout"]
    if v.p.plane:  # PX4 fixed-wing: positions only (a velocity keeps OFFBOARD alive, no more)
        if use_pos_xy and v.airborne:
            z = target[2] if use_pos_z else float(s.hold_z[i])
            plane.px4_offboard_position(v, target[0], target[1], z)
        else:
            v.counters["setpoints_ignored"] += 1
        return
    s.use_acc_ff[i] = use_acc_xy
    ax, ay, az = (a if math.isfinite(a) else 0.0 for a in acc)
    vx, vy, vz = (x if math.isfinite(x) else 0.0 for x in vel)
    if use_pos_xy and not use_vel_xy:
        vx = vy = 0.0
    if not use_acc_xy:
        ax = ay = 0.0
    s.target_acc[i] = (ax, ay, az)
    s.target_vel[i] = (vx, vy, vz)
    airborne = v.airborne
    if use_pos_xy:
        s.target_pos[i] = target
        if airborne:  # a moving target, or a place
            s.ctrl[i] = _TRACK if use_vel_xy else _GOTO
    elif use_vel_xy:
        if airborne:
            s.ctrl[i] = _VELOCITY
    elif use_acc_xy:
        if airborne:
            s.ctrl[i] = _ACCEL
    elif airborne and int(s.ctrl[i]) != _TAKEOFF:
        s.target_vel[i, :2] = 0.0
        s.ctrl[i] = _VELOCITY
    if use_pos_z:
        s.hold_z[i] = target[2]
        s.use_vz[i] = False
    else:
        s.use_vz[i] = use_vz
    s.yaw_target[i] = msg.yaw if not (mask & _YAW) else math.nan
    if not airborne and v.armed and v.p.name == "px4":
        climb = (use_pos_z and target[2] < -0.5) or (use_vz and vel[2] < -0.1)
        if climb:  # PX4 offboard takes off from the ground on a climbing setpoint
            s.ctrl[i] = _VELOCITY
            if use_pos_z:
                s.hold_z[i] = target[2]
    if airborne and s.ctrl[i] == _TAKEOFF:
        s.ctrl[i] = _VELOCITY
    if v.p.name == "px4" or not use_pos_xy:
        v.ctx.sp_deadline[i] = v.ctx.now() + v.params.values["setpoint_timeout"]
    else:  # ArduCopter: a position target has no timeout, nor does it leave one pending
        v.ctx.sp_deadline[i] = math.inf


def on_timeout(v: Vehicle) -> None:
    """No setpoint for the timeout: brake and hold (ArduCopter), leave OFFBOARD (PX4)."""
    v.ctx.sp_deadline[v.index] = math.inf
    v.counters["setpoint_timeouts"] += 1
    if v.p.leaves_guided_on_timeout:
        v.statustext("Offboard signal lost: Hold")
        v.set_mode(v.p.hold_mode)
    else:
        v.hold_here()
