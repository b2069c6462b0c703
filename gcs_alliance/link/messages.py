"""Outgoing MAVLink messages as data (CONTRIBUTING.md rule 3): pure functions that return an
:class:`OutMessage` (a message name and its fields), unit-tested without a socket.

Nothing here encodes bytes or knows a link: :mod:`gcs_alliance.link.codec` turns an
:class:`OutMessage` into a frame with the link's sequence number and our sysid/compid.
Constants and type masks follow docs/mavlink.md ("Identity", "Setpoints", "Missions").
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

FieldValue = int | float | bytes
Vec3 = tuple[float, float, float]

# MAV_TYPE / MAV_AUTOPILOT / MAV_STATE used by our own heartbeat (docs/mavlink.md "Identity").
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

# SET_POSITION_TARGET_LOCAL_NED type_mask bits: a set bit means "ignore this field".
IGNORE_X = 1
IGNORE_Y = 2
IGNORE_Z = 4
IGNORE_VX = 8
IGNORE_VY = 16
IGNORE_VZ = 32
IGNORE_AX = 64
IGNORE_AY = 128
IGNORE_AZ = 256
FORCE_SET = 512
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048
IGNORE_POSITION = IGNORE_X | IGNORE_Y | IGNORE_Z
IGNORE_VELOCITY = IGNORE_VX | IGNORE_VY | IGNORE_VZ
IGNORE_ACCELERATION = IGNORE_AX | IGNORE_AY | IGNORE_AZ
IGNORE_YAWS = IGNORE_YAW | IGNORE_YAW_RATE

# The masks ArduCopter and PX4 both accept (docs/mavlink.md "Setpoints").
TYPE_MASK_VELOCITY = 0x0DC7
TYPE_MASK_ACCELERATION = 0x0C3F
TYPE_MASK_VELOCITY_ACCELERATION = 0x0C07
TYPE_MASK_POSITION_VELOCITY = 0x0DC0
TYPE_MASK_POSITION_VELOCITY_ACCELERATION = 0x0C00
TYPE_MASK_POSITION = 0x0DF8


@dataclass(frozen=True, slots=True)
class OutMessage:
    """A MAVLink message to send: its name (``"COMMAND_LONG"``) and fields in the order given.

    Field names are pymavlink's (the MAVLink XML's); strings are already ``bytes``.
    """

    name: str
    fields: tuple[tuple[str, FieldValue], ...]

    def __getitem__(self, field: str) -> FieldValue:
        for key, value in self.fields:
            if key == field:
                return value
        raise KeyError(f"{self.name} has no field {field!r}")

    def get(self, field: str, default: FieldValue | None = None) -> FieldValue | None:
        try:
            return self[field]
        except KeyError:
            return default

    def as_dict(self) -> dict[str, FieldValue]:
        return dict(self.fields)

    def __iter__(self) -> Iterator[tuple[str, FieldValue]]:
        return iter(self.fields)


def out(name: str, **fields: FieldValue) -> OutMessage:
    """Build an :class:`OutMessage` from keyword fields."""
    return OutMessage(name, tuple(fields.items()))


def _name_bytes(text: str | bytes, size: int) -> bytes:
    raw = text.encode("ascii") if isinstance(text, str) else text
    if len(raw) > size:
        raise ValueError(f"{raw!r} is longer than {size} bytes")
    return raw


# --- identity -------------------------------------------------------------------------------


def heartbeat(
    *,
    type: int = MAV_TYPE_GCS,
    autopilot: int = MAV_AUTOPILOT_INVALID,
    base_mode: int = 0,
    custom_mode: int = 0,
    system_status: int = MAV_STATE_ACTIVE,
) -> OutMessage:
    """Our ground station's HEARTBEAT (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID), sent at 1 Hz."""
    return out(
        "HEARTBEAT",
        type=type,
        autopilot=autopilot,
        base_mode=base_mode,
        custom_mode=custom_mode,
        system_status=system_status,
        mavlink_version=3,
    )


# --- commands ---------------------------------------------------------------------------------


def command_long(
    target_system: int,
    command: int,
    params: Sequence[float] = (),
    *,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
    confirmation: int = 0,
) -> OutMessage:
    """COMMAND_LONG with up to seven params (missing ones are 0). ``confirmation`` counts the
    retransmissions (0 first, then 1, 2, ...)."""
    if len(params) > 7:
        raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(params)}")
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    return out(
        "COMMAND_LONG",
        target_system=target_system,
        target_component=target_component,
        command=command,
        confirmation=confirmation,
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        param5=p[4],
        param6=p[5],
        param7=p[6],
    )


def command_int(
    target_system: int,
    command: int,
    *,
    frame: int,
    params: Sequence[float] = (),
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
) -> OutMessage:
    """COMMAND_INT: four float params, ``x``/``y`` as int (lat/lon in degE7 for global
    frames), ``z`` float. It has no confirmation field; a retry is a plain resend."""
    if len(params) > 4:
        raise ValueError(f"COMMAND_INT takes at most 4 params, got {len(params)}")
    p = [float(v) for v in params] + [0.0] * (4 - len(params))
    return out(
        "COMMAND_INT",
        target_system=target_system,
        target_component=target_component,
        frame=frame,
        command=command,
        current=0,
        autocontinue=0,
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        x=int(x),
        y=int(y),
        z=float(z),
    )


def with_confirmation(message: OutMessage, confirmation: int) -> OutMessage:
    """The same COMMAND_LONG with another confirmation count (other messages unchanged)."""
    if message.name != "COMMAND_LONG":
        return message
    return OutMessage(
        message.name,
        tuple((k, confirmation if k == "confirmation" else v) for k, v in message.fields),
    )


def arm(target_system: int, *, arm: bool = True, force: bool = False) -> OutMessage:
    """MAV_CMD_COMPONENT_ARM_DISARM (400): p1 = 1 arm / 0 disarm; p2 = 21196 forces."""
    return command_long(
        target_system,
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
        (1.0 if arm else 0.0, 21196.0 if force else 0.0),
    )


def takeoff(target_system: int, altitude_m: float | None) -> OutMessage:
    """MAV_CMD_NAV_TAKEOFF (22). ArduPilot: p7 = altitude (relative, GUIDED); PX4: NaN
    params let it use MIS_TAKEOFF_ALT (pass ``altitude_m=None``)."""
    nan = math.nan
    if altitude_m is None:
        return command_long(target_system, mavlink.MAV_CMD_NAV_TAKEOFF, (nan,) * 7)
    return command_long(
        target_system, mavlink.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, nan, nan, nan, altitude_m)
    )


def land(target_system: int) -> OutMessage:
    """MAV_CMD_NAV_LAND (21) at the current position."""
    nan = math.nan
    return command_long(
        target_system, mavlink.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, nan, nan, nan, nan)
    )


def guided_change_heading(
    target_system: int, course_deg: float, lateral_mps2: float, *, target_component: int = 1
) -> OutMessage:
    """MAV_CMD_GUIDED_CHANGE_HEADING (43002), ArduPlane GUIDED: p1 0 = course over ground, p2
    the course in [0, 360) degrees, p3 the centripetal acceleration (m/s^2) it turns at."""
    return command_long(
        target_system, mavlink.MAV_CMD_GUIDED_CHANGE_HEADING,
        (0.0, float(course_deg) % 360.0, float(lateral_mps2)), target_component=target_component,
    )  # fmt: skip


def guided_change_speed(
    target_system: int, airspeed_mps: float, accel_mps2: float, *, target_component: int = 1
) -> OutMessage:
    """MAV_CMD_GUIDED_CHANGE_SPEED (43000): p1 0 = airspeed (ArduPlane denies 1, ground speed),
    p2 the speed (m/s), p3 the rate of change (m/s^2; 0 = at once)."""
    return command_long(
        target_system, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED,
        (0.0, float(airspeed_mps), float(accel_mps2)), target_component=target_component,
    )  # fmt: skip


def guided_change_altitude(
    target_system: int, altitude_amsl_m: float, rate_mps: float, *, target_component: int = 1
) -> OutMessage:
    """MAV_CMD_GUIDED_CHANGE_ALTITUDE (43001) as COMMAND_INT in MAV_FRAME_GLOBAL: z the
    altitude above mean sea level (m; ArduPlane denies z = 0), p3 the climb rate (m/s)."""
    return command_int(
        target_system, mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, frame=mavlink.MAV_FRAME_GLOBAL,
        params=(0.0, 0.0, float(rate_mps)), z=float(altitude_amsl_m),
        target_component=target_component,
    )  # fmt: skip


def do_set_mode(
    target_system: int, custom_mode: int, custom_sub_mode: int = 0, *, base_mode: int = 1
) -> OutMessage:
    """MAV_CMD_DO_SET_MODE (176): p1 base-mode flags (1 = custom mode enabled), p2 custom mode
    (ArduPilot's mode number, PX4's main mode), p3 PX4 sub mode."""
    return command_long(
        target_system,
        mavlink.MAV_CMD_DO_SET_MODE,
        (float(base_mode), float(custom_mode), float(custom_sub_mode)),
    )


def interval_us(rate_hz: float | None) -> float:
    """SET_MESSAGE_INTERVAL's p2: microseconds; ``None`` = the default rate (0),
    ``<= 0`` = off (-1)."""
    if rate_hz is None:
        return 0.0
    if rate_hz <= 0.0:
        return -1.0
    return float(round(1e6 / rate_hz))


def set_message_interval(target_system: int, message_id: int, rate_hz: float | None) -> OutMessage:
    """MAV_CMD_SET_MESSAGE_INTERVAL (511): p1 message id, p2 interval in us (-1 off, 0
    default)."""
    return command_long(
        target_system,
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
        (float(message_id), interval_us(rate_hz)),
    )


def request_message(target_system: int, message_id: int, *params: float) -> OutMessage:
    """MAV_CMD_REQUEST_MESSAGE (512): p1 message id, p2.. the message's own parameters."""
    return command_long(
        target_system, mavlink.MAV_CMD_REQUEST_MESSAGE, (float(message_id), *params)
    )


# --- setpoints --------------------------------------------------------------------------------


def setpoint_type_mask(
    *,
    position: bool,
    velocity: bool,
    acceleration: bool,
    yaw: bool = False,
    yaw_rate: bool = False,
    z_only: bool = False,
) -> int:
    """The type_mask that uses exactly the fields given (a set bit ignores a field).

    ``z_only`` uses z of the position but ignores x and y (PX4 honours per-axis masks;
    ArduCopter treats a partly ignored position as used, see docs/link-layer.md).
    """
    mask = 0
    if not position:
        mask |= IGNORE_X | IGNORE_Y if z_only else IGNORE_POSITION
    if not velocity:
        mask |= IGNORE_VELOCITY
    if not acceleration:
        mask |= IGNORE_ACCELERATION
    if not yaw:
        mask |= IGNORE_YAW
    if not yaw_rate:
        mask |= IGNORE_YAW_RATE
    return mask


def set_position_target_local_ned(
    target_system: int,
    *,
    time_boot_ms: int,
    position: Vec3 | None = None,
    z: float | None = None,
    velocity: Vec3 | None = None,
    acceleration: Vec3 | None = None,
    yaw: float | None = None,
    yaw_rate: float | None = None,
    type_mask: int | None = None,
    frame: int = MAV_FRAME_LOCAL_NED,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
) -> OutMessage:
    """SET_POSITION_TARGET_LOCAL_NED in the given frame (default MAV_FRAME_LOCAL_NED).

    ``position`` (north, east, down, m), or only ``z`` (down, m); ``velocity`` m/s;
    ``acceleration`` m/s^2; ``yaw`` rad; ``yaw_rate`` rad/s. The type mask is computed from
    the fields given unless ``type_mask`` is passed. ``time_boot_ms`` is our own clock in ms.
    """
    if position is not None and z is not None:
        raise ValueError("give either position or z, not both")
    if type_mask is None:
        type_mask = setpoint_type_mask(
            position=position is not None,
            velocity=velocity is not None,
            acceleration=acceleration is not None,
            yaw=yaw is not None,
            yaw_rate=yaw_rate is not None,
            z_only=z is not None,
        )
    x, y, zz = position if position is not None else (0.0, 0.0, 0.0 if z is None else z)
    vx, vy, vz = velocity if velocity is not None else (0.0, 0.0, 0.0)
    ax, ay, az = acceleration if acceleration is not None else (0.0, 0.0, 0.0)
    return OutMessage(
        "SET_POSITION_TARGET_LOCAL_NED",
        (
            ("time_boot_ms", int(time_boot_ms) & 0xFFFFFFFF),
            ("target_system", target_system),
            ("target_component", target_component),
            ("coordinate_frame", frame),
            ("type_mask", type_mask),
            ("x", float(x)),
            ("y", float(y)),
            ("z", float(zz)),
            ("vx", float(vx)),
            ("vy", float(vy)),
            ("vz", float(vz)),
            ("afx", float(ax)),
            ("afy", float(ay)),
            ("afz", float(az)),
            ("yaw", 0.0 if yaw is None else float(yaw)),
            ("yaw_rate", 0.0 if yaw_rate is None else float(yaw_rate)),
        ),
    )


def set_position_target_global_int(
    target_system: int,
    *,
    time_boot_ms: int,
    lat_int: int,
    lon_int: int,
    alt_m: float,
    frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
) -> OutMessage:
    """A position-only SET_POSITION_TARGET_GLOBAL_INT (degE7, ``alt_m`` in ``frame``: default
    above home)."""
    return OutMessage(
        "SET_POSITION_TARGET_GLOBAL_INT",
        (
            ("time_boot_ms", int(time_boot_ms) & 0xFFFFFFFF),
            ("target_system", target_system),
            ("target_component", target_component),
            ("coordinate_frame", frame),
            ("type_mask", TYPE_MASK_POSITION),
            ("lat_int", int(lat_int)),
            ("lon_int", int(lon_int)),
            ("alt", float(alt_m)),
            ("vx", 0.0),
            ("vy", 0.0),
            ("vz", 0.0),
            ("afx", 0.0),
            ("afy", 0.0),
            ("afz", 0.0),
            ("yaw", 0.0),
            ("yaw_rate", 0.0),
        ),
    )


# --- parameters ---------------------------------------------------------------------------------


def param_request_list(
    target_system: int, target_component: int = MAV_COMP_ID_AUTOPILOT1
) -> OutMessage:
    return out("PARAM_REQUEST_LIST", target_system=target_system, target_component=target_component)


def param_request_read(
    target_system: int,
    name: str | None = None,
    index: int = -1,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
) -> OutMessage:
    """PARAM_REQUEST_READ by name (index -1) or by index (empty name)."""
    if name is None and index < 0:
        raise ValueError("give a parameter name or an index >= 0")
    return out(
        "PARAM_REQUEST_READ",
        target_system=target_system,
        target_component=target_component,
        param_id=_name_bytes(name or "", 16),
        param_index=-1 if name is not None else index,
    )


def param_set(
    target_system: int,
    name: str,
    value: float,
    param_type: int = mavlink.MAV_PARAM_TYPE_REAL32,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
) -> OutMessage:
    return out(
        "PARAM_SET",
        target_system=target_system,
        target_component=target_component,
        param_id=_name_bytes(name, 16),
        param_value=float(value),
        param_type=param_type,
    )


# --- missions -----------------------------------------------------------------------------------


def mission_count(
    target_system: int,
    count: int,
    mission_type: int = 0,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
) -> OutMessage:
    return out(
        "MISSION_COUNT",
        target_system=target_system,
        target_component=target_component,
        count=count,
        mission_type=mission_type,
    )


def mission_request_list(
    target_system: int, mission_type: int = 0, target_component: int = MAV_COMP_ID_AUTOPILOT1
) -> OutMessage:
    return out(
        "MISSION_REQUEST_LIST",
        target_system=target_system,
        target_component=target_component,
        mission_type=mission_type,
    )


def mission_request_int(
    target_system: int,
    seq: int,
    mission_type: int = 0,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
) -> OutMessage:
    return out(
        "MISSION_REQUEST_INT",
        target_system=target_system,
        target_component=target_component,
        seq=seq,
        mission_type=mission_type,
    )


def mission_item_int(
    target_system: int,
    seq: int,
    *,
    frame: int,
    command: int,
    x: int,
    y: int,
    z: float,
    params: Sequence[float] = (),
    current: int = 0,
    autocontinue: int = 1,
    mission_type: int = 0,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
) -> OutMessage:
    """MISSION_ITEM_INT: ``x``/``y`` degE7 (or local units scaled by 1e4), ``z`` metres."""
    if len(params) > 4:
        raise ValueError(f"MISSION_ITEM_INT takes at most 4 params, got {len(params)}")
    p = [float(v) for v in params] + [0.0] * (4 - len(params))
    return out(
        "MISSION_ITEM_INT",
        target_system=target_system,
        target_component=target_component,
        seq=seq,
        frame=frame,
        command=command,
        current=current,
        autocontinue=autocontinue,
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        x=int(x),
        y=int(y),
        z=float(z),
        mission_type=mission_type,
    )


def mission_ack(
    target_system: int,
    result: int = 0,
    mission_type: int = 0,
    target_component: int = MAV_COMP_ID_AUTOPILOT1,
) -> OutMessage:
    return out(
        "MISSION_ACK",
        target_system=target_system,
        target_component=target_component,
        type=result,
        mission_type=mission_type,
    )


def mission_clear_all(
    target_system: int, mission_type: int = 0, target_component: int = MAV_COMP_ID_AUTOPILOT1
) -> OutMessage:
    return out(
        "MISSION_CLEAR_ALL",
        target_system=target_system,
        target_component=target_component,
        mission_type=mission_type,
    )


def mission_set_current(
    target_system: int, seq: int, target_component: int = MAV_COMP_ID_AUTOPILOT1
) -> OutMessage:
    return out(
        "MISSION_SET_CURRENT",
        target_system=target_system,
        target_component=target_component,
        seq=seq,
    )
