"""Commands: COMMAND_LONG and COMMAND_INT, each answered by one COMMAND_ACK from compid 1 to
the sender; the legacy SET_MODE message; MAVFTP (refused).

:data:`COMMANDS` maps each MAV_CMD the mock serves to a handler ``(vehicle, params, frame) ->
MAV_RESULT``; any other command is answered UNSUPPORTED. ``params`` are the seven command
parameters as floats (COMMAND_INT's x/y scaled back to degrees, 0/0 read as unset: NaN) and
``frame`` the COMMAND_INT frame (-1 for COMMAND_LONG). A refusal says why in a STATUSTEXT and
answers the personality's refusal result (:meth:`Vehicle.refuse`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import mission_exec, plane, telemetry
from sitl_mock.params import send_param
from sitl_mock.personality import Behaviour
from sitl_mock.setpoints import ABSURD_VEL_MPS
from sitl_mock.streams import STREAM_INDEX

if TYPE_CHECKING:
    from sitl_mock.vehicle import Vehicle

ACCEPTED: Final[int] = mavlink.MAV_RESULT_ACCEPTED
DENIED: Final[int] = mavlink.MAV_RESULT_DENIED
UNSUPPORTED: Final[int] = mavlink.MAV_RESULT_UNSUPPORTED

#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arming/disarming past the checks.
FORCE_MAGIC = 21196
#: COMMAND_INT frames whose x/y are degrees * 1e7 (others: local metres * 1e4).
_GLOBAL_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
#: Frames whose altitude is relative to home.
_RELATIVE_ALT_FRAMES = frozenset(
    {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)

CommandHandler = Callable[["Vehicle", list[float], int], int]


# -- inbound ------------------------------------------------------------------------------------
def on_command_long(v: Vehicle, msg: Any) -> None:
    params = [
        msg.param1,
        msg.param2,
        msg.param3,
        msg.param4,
        msg.param5,
        msg.param6,
        msg.param7,
    ]
    _command(v, msg, msg.command, params, -1)


def on_command_int(v: Vehicle, msg: Any) -> None:
    scale = 1e-7 if msg.frame in _GLOBAL_FRAMES else 1e-4
    params = [
        msg.param1,
        msg.param2,
        msg.param3,
        msg.param4,
        msg.x * scale,
        msg.y * scale,
        msg.z,
    ]
    if msg.x == 0 and msg.y == 0:
        params[4] = params[5] = math.nan  # COMMAND_INT: 0 lat/lon means "unset" (e.g. 192)
    _command(v, msg, msg.command, params, msg.frame)


def _command(v: Vehicle, msg: Any, command: int, params: list[float], frame: int) -> None:
    handler: CommandHandler | None = None
    if plane.is_arduplane(v):
        handler = plane.PLANE_COMMANDS.get(command)
    elif v.p.plane:
        handler = plane.PX4_PLANE_COMMANDS.get(command)
    if handler is None:
        handler = COMMANDS.get(command)
    v.after_ack.clear()
    if handler is None:
        v.counters["commands_unsupported"] += 1
        result = UNSUPPORTED
    else:
        result = handler(v, params, frame)
    v.counters["commands"] += 1
    if result != ACCEPTED:
        v.counters["commands_refused"] += 1
    v.send(mavlink.MAVLink_command_ack_message(
        command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))  # fmt: skip
    for out in v.after_ack:
        v.send(out)
    v.after_ack.clear()


def _answer(v: Vehicle, msg: Any) -> None:
    """A requested message: ArduPilot sends it right after the COMMAND_ACK (as recorded),
    PX4 before it."""
    if v.p.name == "ardupilot":
        v.after_ack.append(msg)
    else:
        v.send(msg)


def on_set_mode(v: Vehicle, msg: Any) -> None:
    """The legacy SET_MODE message (ArduPilot acks it as a command numbered by its msgid)."""
    custom = msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    mode = v.p.mode_by_number(msg.custom_mode) if custom else None
    result = v.change_mode(mode) if mode is not None else v.p.refusal
    if v.p.acks_set_mode_message:
        v.send(mavlink.MAVLink_command_ack_message(
            mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, msg.get_srcSystem(),
            msg.get_srcComponent()))  # fmt: skip


def on_rc_override(v: Vehicle, msg: Any) -> None:
    """RC_CHANNELS_OVERRIDE: sticks at the channels' values; the mock only notes that the pilot
    is there (sticks centred: a pilot mode holds instead of descending)."""
    if any(getattr(msg, f"chan{k}_raw") not in (0, 65535) for k in range(1, 5)):
        v.rc_override_t = v.ctx.now()
        v.pilot_update(v.rc_override_t)


def on_ftp(v: Vehicle, msg: Any) -> None:
    """MAVFTP is not served: NAK every request (error FileNotFound) so clients fall back."""
    payload = list(msg.payload)
    seq = payload[0] | payload[1] << 8
    reply = [0] * 251
    reply[0], reply[1] = (seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF
    reply[2] = payload[2]  # session
    reply[3] = mavlink.MAV_FTP_OPCODE_NAK
    reply[4] = 1  # size
    reply[5] = payload[3]  # req_opcode
    reply[12] = mavlink.MAV_FTP_ERR_FILENOTFOUND
    v.send(mavlink.MAVLink_file_transfer_protocol_message(
        0, msg.get_srcSystem(), msg.get_srcComponent(), reply))  # fmt: skip


# -- arming, takeoff, modes ---------------------------------------------------------------------
#: STATUSTEXTs (severity 2) beside the COMMAND_ACK FAILED of an arming before pre-arm passed
_AP_TOO_EARLY = (
    "Arm: Accels inconsistent",
    "Arm: EKF attitude is bad",
    "Arm: AHRS: not using configured AHRS type",
)


def cmd_arm(v: Vehicle, p: list[float], frame: int) -> int:
    force = p[1] == FORCE_MAGIC
    if p[0] == 1.0:
        if v.armed:
            return ACCEPTED
        ap = v.p.name == "ardupilot"
        crit = mavlink.MAV_SEVERITY_CRITICAL if ap else mavlink.MAV_SEVERITY_WARNING
        if not v.ready and not force:
            if ap:  # what ArduCopter 4.7 SITL said when armed too early (Scenario 0)
                for text in _AP_TOO_EARLY[:-1]:
                    v.statustext(text, crit)
                return v.refuse(_AP_TOO_EARLY[-1], crit)
            return v.refuse("PreArm: Need Position Estimate")
        if v.mode.behaviour in (Behaviour.RTL, Behaviour.LAND) and not force:
            return v.refuse(
                "Arm: Mode not armable" if ap else f"Arm: Mode {v.mode.name} not armable", crit
            )
        if v.battery_fraction() <= 0.0:
            return v.refuse(
                "PreArm: Battery below minimum" if ap else "PreArm: Battery empty", crit
            )
        v.armed = True
        armed_text = "Throttle armed" if plane.is_arduplane(v) else "Arming motors"
        v.statustext(armed_text, mavlink.MAV_SEVERITY_INFO)
        if ap:  # ArduPilot resets home to where it arms and says so (Copter and Plane recorded)
            pos = v.ctx.state.pos[v.index]
            v.home_ned = (float(pos[0]), float(pos[1]), float(pos[2]))
            v.home_global = v.ctx.geo.point_to_global(*v.home_ned)
            v.send(telemetry.home_position(v))
        if v.mode.behaviour == Behaviour.AUTO:
            mission_exec.start_mission(v)
        elif v.mode.behaviour == Behaviour.TAKEOFF:
            v.takeoff_now()
        return ACCEPTED
    if p[0] == 0.0:
        if not v.armed:
            return ACCEPTED
        if v.airborne and not force:
            return v.refuse("Disarm: vehicle in flight")
        v.disarm(crash=v.airborne)
        return ACCEPTED
    return DENIED


def cmd_takeoff(v: Vehicle, p: list[float], frame: int) -> int:
    if not v.armed:
        return v.refuse("Takeoff: not armed")
    if v.airborne:
        return v.refuse("Takeoff: already flying")
    alt = p[6]
    if v.p.takeoff_param7_is_amsl:
        alt = alt - v.ctx.geo.alt0 if math.isfinite(alt) else v.params.values["takeoff_alt"]
    else:
        if v.mode.behaviour != Behaviour.GUIDED:
            return v.refuse("Takeoff: not in GUIDED")
        if not math.isfinite(alt) or alt <= 0:
            alt = v.params.values["takeoff_alt"]
    if not math.isfinite(alt) or alt <= 0.0 or alt > 10_000.0:
        return v.refuse("Takeoff: bad altitude")
    if v.p.takeoff_mode is not None:
        v.mode = v.p.takeoff_mode
    if v.p.plane:
        plane.start_takeoff(v, alt)
    else:
        v.start_takeoff(alt)
    return ACCEPTED


def cmd_land(v: Vehicle, p: list[float], frame: int) -> int:
    return v.change_mode(v.p.land_mode)


def cmd_rtl(v: Vehicle, p: list[float], frame: int) -> int:
    return v.change_mode(v.p.rtl_mode)


def cmd_set_mode(v: Vehicle, p: list[float], frame: int) -> int:
    custom = int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED if math.isfinite(p[0]) else 0
    if not custom:
        return DENIED  # only custom modes (base mode flag 1) are supported
    mode = v.p.decode_set_mode(p[1], p[2])
    if mode is None:
        return v.refuse("Unknown mode")
    return v.change_mode(mode)


# -- streams and requests -----------------------------------------------------------------------
def cmd_set_message_interval(v: Vehicle, p: list[float], frame: int) -> int:
    if not math.isfinite(p[0]):
        return DENIED
    ok = v.ctx.streams.set_interval(v.index, int(p[0]), p[1], v.ctx.now())
    return ACCEPTED if ok else v.p.refusal


def cmd_get_message_interval(v: Vehicle, p: list[float], frame: int) -> int:
    if not math.isfinite(p[0]) or int(p[0]) not in STREAM_INDEX:
        return v.p.refusal
    msgid = int(p[0])
    v.send(mavlink.MAVLink_message_interval_message(
        msgid, v.ctx.streams.interval_us(v.index, msgid)))  # fmt: skip
    return ACCEPTED


def cmd_request_message(v: Vehicle, p: list[float], frame: int) -> int:
    if not math.isfinite(p[0]):
        return DENIED
    msgid = int(p[0])
    if msgid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        _answer(v, telemetry.autopilot_version(v))
        return ACCEPTED
    if msgid == mavlink.MAVLINK_MSG_ID_PARAM_VALUE:  # p2 = index
        if math.isfinite(p[1]) and 0 <= int(p[1]) < len(v.params):
            send_param(v, int(p[1]))
            return ACCEPTED
        return v.p.refusal
    msg = telemetry.build(v, msgid)
    if msg is None:
        return v.p.refusal
    _answer(v, msg)
    return ACCEPTED


def cmd_reboot(v: Vehicle, p: list[float], frame: int) -> int:
    """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: p1 1 (or 3, to the bootloader: the mock just
    reboots) reboots the autopilot once the ACK is out (:meth:`Vehicle.reboot`); refused while
    armed, as ArduPilot and PX4 refuse it (from their source; not traced)."""
    if v.armed:
        return v.refuse("Reboot refused: vehicle armed")
    if p[0] not in (1.0, 3.0):
        return UNSUPPORTED  # 0: nothing for the autopilot; 2: shutdown (a SITL cannot)
    v.reboot_due = True
    return ACCEPTED


def cmd_autopilot_capabilities(v: Vehicle, p: list[float], frame: int) -> int:
    _answer(v, telemetry.autopilot_version(v))
    return ACCEPTED


# -- home, speed, position ----------------------------------------------------------------------
def cmd_get_home(v: Vehicle, p: list[float], frame: int) -> int:
    v.send(telemetry.home_position(v))
    return ACCEPTED


def cmd_set_home(v: Vehicle, p: list[float], frame: int) -> int:
    if p[0] == 1.0:
        pos = v.ctx.state.pos[v.index]
        v.home_ned = (float(pos[0]), float(pos[1]), float(pos[2]))
    else:
        lat, lon, alt = p[4], p[5], p[6]
        if not all(math.isfinite(x) for x in (lat, lon, alt)) or abs(lat) > 90 or abs(lon) > 180:
            return DENIED
        v.home_ned = v.ctx.geo.to_ned(lat, lon, alt)
    v.home_global = v.ctx.geo.point_to_global(*v.home_ned)
    v.send(telemetry.home_position(v))
    return ACCEPTED


def cmd_change_speed(v: Vehicle, p: list[float], frame: int) -> int:
    speed = p[1]
    if not math.isfinite(speed) or speed <= 0 or speed > ABSURD_VEL_MPS:
        return DENIED
    v.params.values["cruise_speed"] = min(speed, v.params.values["v_max"])
    v.apply_params()
    return ACCEPTED


def cmd_reposition(v: Vehicle, p: list[float], frame: int) -> int:
    """DO_REPOSITION: fly to lat/lon/alt (p5..p7, NaN keeps the current value)."""
    if not v.airborne or not v.armed:
        return v.refuse("Reposition: not flying")
    s = v.ctx.state
    i = v.index
    n, e, d = (float(x) for x in s.pos[i])
    lat, lon, alt = p[4], p[5], p[6]
    geo = v.ctx.geo
    if math.isfinite(lat) and math.isfinite(lon):
        if abs(lat) > 90 or abs(lon) > 180:
            return DENIED
        n, e, _ = geo.to_ned(lat, lon, geo.alt0)
    if math.isfinite(alt):
        d = -alt if frame in _RELATIVE_ALT_FRAMES else geo.alt0 - alt
    v.mode = v.p.guided_mode if v.p.name == "ardupilot" else v.p.hold_mode
    v.mission_running = False
    v.ctx.sp_deadline[i] = math.inf
    v.goto(n, e, d)
    return ACCEPTED


# -- missions -----------------------------------------------------------------------------------
def cmd_set_mission_current(v: Vehicle, p: list[float], frame: int) -> int:
    if not math.isfinite(p[0]) or not v.mission.set_current(int(p[0])):
        return DENIED
    v.send(v.mission.current_message(v.mission_running))
    if v.mission_running:
        mission_exec.fly_current_item(v)
    return ACCEPTED


def cmd_mission_start(v: Vehicle, p: list[float], frame: int) -> int:
    first = int(p[0]) if math.isfinite(p[0]) and p[0] > 0 else None
    if first is not None and first < len(v.mission.missions[0]):
        v.mission.current = first
    return v.change_mode(v.p.auto_mode)


COMMANDS: dict[int, CommandHandler] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: cmd_arm,
    mavlink.MAV_CMD_NAV_TAKEOFF: cmd_takeoff,
    mavlink.MAV_CMD_NAV_LAND: cmd_land,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: cmd_rtl,
    mavlink.MAV_CMD_DO_SET_MODE: cmd_set_mode,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: cmd_set_message_interval,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: cmd_get_message_interval,
    mavlink.MAV_CMD_REQUEST_MESSAGE: cmd_request_message,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: cmd_autopilot_capabilities,
    mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: cmd_reboot,
    mavlink.MAV_CMD_GET_HOME_POSITION: cmd_get_home,
    mavlink.MAV_CMD_DO_SET_HOME: cmd_set_home,
    mavlink.MAV_CMD_DO_CHANGE_SPEED: cmd_change_speed,
    mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: cmd_set_mission_current,
    mavlink.MAV_CMD_MISSION_START: cmd_mission_start,
    mavlink.MAV_CMD_DO_REPOSITION: cmd_reposition,
}
