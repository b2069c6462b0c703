"""Autopilot personalities: ArduCopter and PX4 mode numbers and command behaviour.

Everything that differs between the two autopilots on the wire lives in one frozen
:class:`Personality`; the vehicle's protocol code asks it. Modes are :class:`Mode` enums, one
:class:`~enum.IntEnum` per autopilot (:class:`CopterMode`, :class:`Px4Mode`) whose values are
the real ``custom_mode`` numbers (docs/mavlink.md, Modes) and whose names print as the
autopilots name them (``GUIDED``, ``OFFBOARD``). The mock's flight code only knows a handful of
*behaviours* (hold, guided, auto, rtl, land, takeoff); each mode carries one.

Fixed-wing vehicles get a personality of their own (:func:`for_vehicle`) when the swarm is
configured with ``fixed_wing="plane"``: :data:`ARDUPLANE` (HEARTBEAT type FIXED_WING, the Plane
mode numbers :class:`PlaneMode`, ArduPlane's parameters and guidance, sitl_mock/plane.py) or
:data:`PX4_FW` (PX4's modes, which are the same for every airframe, with fixed-wing offboard
and take-off). With the default ``fixed_wing="copter"`` a fixed-wing vehicle keeps the swarm's
multirotor personality (ArduCopter modes, HEARTBEAT type QUADROTOR, on PX4 too)
and only its dynamics (v_min > 0) differ: what the ground station flew before it spoke
fixed-wing (issue 15).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum, StrEnum
from types import MappingProxyType
from typing import Literal

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class Behaviour(StrEnum):
    """What the vehicle's flight code does in a mode."""

    HOLD = "hold"  # hold position (manual modes too: the mock has no sticks)
    # ArduCopter's pilot modes with SITL's RC (throttle at minimum): descend at PILOT_SPEED_UP,
    # land, disarm after DISARM_DELAY; an RC override at mid stick holds
    PILOT = "pilot"
    GUIDED = "guided"  # follow SET_POSITION_TARGET_* setpoints (GUIDED / OFFBOARD)
    AUTO = "auto"  # fly the uploaded mission
    RTL = "rtl"
    LAND = "land"
    TAKEOFF = "takeoff"


class Mode(IntEnum):
    """A flight mode: its value is the HEARTBEAT ``custom_mode``, its name the autopilot's.

    Each member also carries its :class:`Behaviour` and whether entering it needs a position
    estimate. ``str(mode)`` is the name (``f"{mode}"`` prints ``GUIDED``, not ``4``).
    """

    behaviour: Behaviour
    needs_position: bool

    def __new__(cls, custom_mode: int, behaviour: Behaviour, needs_position: bool = True) -> Mode:
        member = int.__new__(cls, custom_mode)
        member._value_ = custom_mode
        member.behaviour = behaviour
        member.needs_position = needs_position
        return member

    @property
    def custom_mode(self) -> int:
        return int(self)

    def __str__(self) -> str:
        return self.name


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode = main << 16 | sub << 24 (docs/mavlink.md, Modes)."""
    return (main << 16) | (sub << 24)


# PX4's own numbering (px4_custom_mode.h), not a MAVLink enum.
PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO = 1, 2, 3, 4
PX4_MAIN_OFFBOARD, PX4_MAIN_STABILIZED = 6, 7
PX4_AUTO_TAKEOFF, PX4_AUTO_LOITER, PX4_AUTO_MISSION, PX4_AUTO_RTL, PX4_AUTO_LAND = 2, 3, 4, 5, 6

B = Behaviour


class CopterMode(Mode):
    """ArduCopter's modes (the ones the mock flies), numbered as pymavlink's COPTER_MODE_*."""

    STABILIZE = mavlink.COPTER_MODE_STABILIZE, B.HOLD, False
    ALT_HOLD = mavlink.COPTER_MODE_ALT_HOLD, B.PILOT, False
    AUTO = mavlink.COPTER_MODE_AUTO, B.AUTO
    GUIDED = mavlink.COPTER_MODE_GUIDED, B.GUIDED
    LOITER = mavlink.COPTER_MODE_LOITER, B.PILOT
    RTL = mavlink.COPTER_MODE_RTL, B.RTL
    LAND = mavlink.COPTER_MODE_LAND, B.LAND, False
    BRAKE = mavlink.COPTER_MODE_BRAKE, B.HOLD
    POSHOLD = mavlink.COPTER_MODE_POSHOLD, B.PILOT


class PlaneMode(Mode):
    """ArduPlane's modes (the Plane mode enum, pymavlink's PLANE_MODE_*). The stick modes hold
    (circle) in the mock, which has no sticks; CIRCLE and LOITER circle where they start."""

    MANUAL = mavlink.PLANE_MODE_MANUAL, B.HOLD, False
    CIRCLE = mavlink.PLANE_MODE_CIRCLE, B.HOLD, False
    STABILIZE = mavlink.PLANE_MODE_STABILIZE, B.HOLD, False
    TRAINING = mavlink.PLANE_MODE_TRAINING, B.HOLD, False
    ACRO = mavlink.PLANE_MODE_ACRO, B.HOLD, False
    FBWA = mavlink.PLANE_MODE_FLY_BY_WIRE_A, B.HOLD, False
    FBWB = mavlink.PLANE_MODE_FLY_BY_WIRE_B, B.HOLD, False
    CRUISE = mavlink.PLANE_MODE_CRUISE, B.HOLD, False
    AUTO = mavlink.PLANE_MODE_AUTO, B.AUTO
    RTL = mavlink.PLANE_MODE_RTL, B.RTL
    LOITER = mavlink.PLANE_MODE_LOITER, B.HOLD
    TAKEOFF = mavlink.PLANE_MODE_TAKEOFF, B.TAKEOFF
    GUIDED = mavlink.PLANE_MODE_GUIDED, B.GUIDED


class Px4Mode(Mode):
    """PX4's modes: custom_mode = main << 16 | sub << 24 (:func:`px4_custom_mode`)."""

    MANUAL = px4_custom_mode(PX4_MAIN_MANUAL), B.HOLD, False
    ALTCTL = px4_custom_mode(PX4_MAIN_ALTCTL), B.HOLD, False
    POSCTL = px4_custom_mode(PX4_MAIN_POSCTL), B.HOLD
    TAKEOFF = px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF), B.TAKEOFF
    HOLD = px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER), B.HOLD
    MISSION = px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_MISSION), B.AUTO
    RTL = px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_RTL), B.RTL
    LAND = px4_custom_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND), B.LAND, False
    OFFBOARD = px4_custom_mode(PX4_MAIN_OFFBOARD), B.GUIDED
    STABILIZED = px4_custom_mode(PX4_MAIN_STABILIZED), B.HOLD, False


@dataclass(frozen=True)
class Personality:
    """One autopilot's conventions (see the module docstring)."""

    name: Literal["ardupilot", "px4"]
    autopilot: int  # MAV_AUTOPILOT
    modes: type[Mode]
    default_mode: Mode
    guided_mode: Mode  # the mode in which setpoints are accepted
    auto_mode: Mode
    hold_mode: Mode
    land_mode: Mode
    rtl_mode: Mode
    takeoff_mode: Mode | None  # PX4 has a TAKEOFF mode; ArduCopter takes off in GUIDED
    mode_after_takeoff: Mode | None  # None: stay in the mode the takeoff was commanded in
    setpoint_timeout_s: float
    leaves_guided_on_timeout: bool  # PX4 leaves OFFBOARD; ArduCopter brakes and stays GUIDED
    refusal: int  # MAV_RESULT for a command refused in this state
    mission_starts_at: int  # ArduPilot: item 0 is home, flying starts at 1
    accepts_setpoint_frames: frozenset[int]
    rejects_force_bit: bool
    takeoff_param7_is_amsl: bool
    acks_set_mode_message: bool
    #: a fixed-wing personality (ArduPlane, PX4 fixed-wing): plane kinematics and guidance
    plane: bool = False
    #: its parameter table (sitl_mock/params.py PARAM_TABLES)
    param_table: str = ""

    def mav_type(self, kind: str) -> int:
        """HEARTBEAT type: FIXED_WING for a plane personality; a fixed-wing vehicle with the
        multirotor personality (``fixed_wing="copter"``) says QUADROTOR on PX4 too, since the
        ground station flies a fixed wing by its HEARTBEAT type (course and airspeed, not the
        velocity setpoints that personality flies)."""
        if self.plane:
            return int(mavlink.MAV_TYPE_FIXED_WING)
        return int(mavlink.MAV_TYPE_QUADROTOR)

    def mode(self, which: str | Mode) -> Mode:
        """This autopilot's mode by name (``"GUIDED"``) or as a member; KeyError if unknown."""
        return _mode_index(self)[which if isinstance(which, str) else which.name]

    def mode_by_number(self, custom_mode: int) -> Mode | None:
        return _mode_numbers(self).get(custom_mode)

    def decode_set_mode(self, param2: float, param3: float) -> Mode | None:
        """The mode a DO_SET_MODE (p2 custom mode, p3 PX4 sub mode) asks for, or None."""
        if not (math.isfinite(param2) and math.isfinite(param3)):
            return None
        if self.name == "px4":
            main, sub = int(param2), int(param3)
            if main == PX4_MAIN_AUTO and sub == 0:
                sub = PX4_AUTO_LOITER  # AUTO without a sub mode: PX4 goes to Hold (AUTO.LOITER)
            if main != PX4_MAIN_AUTO:
                sub = 0
            return self.mode_by_number(px4_custom_mode(main, sub))
        return self.mode_by_number(int(param2))


_MODE_INDEX: dict[str, MappingProxyType[str, Mode]] = {}
_MODE_NUMBERS: dict[str, MappingProxyType[int, Mode]] = {}


def _mode_index(p: Personality) -> MappingProxyType[str, Mode]:
    idx = _MODE_INDEX.get(p.modes.__name__)
    if idx is None:
        idx = MappingProxyType({m.name: m for m in p.modes})
        _MODE_INDEX[p.modes.__name__] = idx
    return idx


def _mode_numbers(p: Personality) -> MappingProxyType[int, Mode]:
    idx = _MODE_NUMBERS.get(p.modes.__name__)
    if idx is None:
        idx = MappingProxyType({int(m): m for m in p.modes})
        _MODE_NUMBERS[p.modes.__name__] = idx
    return idx


ARDUCOPTER = Personality(
    name="ardupilot",
    autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=CopterMode,
    default_mode=CopterMode.STABILIZE,
    guided_mode=CopterMode.GUIDED,
    auto_mode=CopterMode.AUTO,
    hold_mode=CopterMode.LOITER,
    land_mode=CopterMode.LAND,
    rtl_mode=CopterMode.RTL,
    takeoff_mode=None,
    mode_after_takeoff=None,
    setpoint_timeout_s=3.0,
    leaves_guided_on_timeout=False,
    refusal=mavlink.MAV_RESULT_FAILED,
    mission_starts_at=1,
    accepts_setpoint_frames=frozenset(
        {
            mavlink.MAV_FRAME_LOCAL_NED,
            mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
            mavlink.MAV_FRAME_BODY_NED,
            mavlink.MAV_FRAME_BODY_OFFSET_NED,
        }
    ),
    rejects_force_bit=True,
    takeoff_param7_is_amsl=False,
    acks_set_mode_message=False,
    param_table="ardupilot",
)

#: ArduPlane 4.7 as recorded (docs/sitl-mock.md, "Fixed-wing personalities"): MANUAL at boot,
#: GUIDED flies to and circles a guided target (no setpoint timeout: no GUID_TIMEOUT exists),
#: TAKEOFF mode takes off, refusals answer FAILED.
ARDUPLANE = replace(
    ARDUCOPTER,
    modes=PlaneMode,
    default_mode=PlaneMode.MANUAL,
    guided_mode=PlaneMode.GUIDED,
    auto_mode=PlaneMode.AUTO,
    hold_mode=PlaneMode.LOITER,
    land_mode=PlaneMode.RTL,  # no LAND mode: a plane asked to land without a mission returns
    rtl_mode=PlaneMode.RTL,
    takeoff_mode=PlaneMode.TAKEOFF,
    setpoint_timeout_s=math.inf,
    accepts_setpoint_frames=frozenset({mavlink.MAV_FRAME_LOCAL_OFFSET_NED}),
    plane=True,
    param_table="arduplane",
)

PX4 = Personality(
    name="px4",
    autopilot=mavlink.MAV_AUTOPILOT_PX4,
    modes=Px4Mode,
    default_mode=Px4Mode.HOLD,
    guided_mode=Px4Mode.OFFBOARD,
    auto_mode=Px4Mode.MISSION,
    hold_mode=Px4Mode.HOLD,
    land_mode=Px4Mode.LAND,
    rtl_mode=Px4Mode.RTL,
    takeoff_mode=Px4Mode.TAKEOFF,
    mode_after_takeoff=Px4Mode.HOLD,
    setpoint_timeout_s=1.0,  # COM_OF_LOSS_T's default (PX4 parameter reference)
    leaves_guided_on_timeout=True,
    refusal=mavlink.MAV_RESULT_DENIED,
    mission_starts_at=0,
    accepts_setpoint_frames=frozenset({mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED}),
    rejects_force_bit=False,
    takeoff_param7_is_amsl=True,
    acks_set_mode_message=False,
    param_table="px4",
)

#: PX4 fixed-wing (v1.15, docs/sitl-mock.md): the same modes and offboard rules as PX4, flown
#: as a plane: position setpoints are flown straight at (and overflown, never circled) at
#: FW_AIRSPD_TRIM, velocity setpoints are not flown, AUTO.TAKEOFF climbs out along the heading
#: (sitl_mock/plane.py).
PX4_FW = replace(PX4, plane=True, param_table="px4_fw")

PERSONALITIES: MappingProxyType[str, Personality] = MappingProxyType(
    {"ardupilot": ARDUCOPTER, "px4": PX4}
)
FIXED_WING_PERSONALITIES: MappingProxyType[str, Personality] = MappingProxyType(
    {"ardupilot": ARDUPLANE, "px4": PX4_FW}
)


def for_vehicle(autopilot: str, kind: str, fixed_wing: str) -> Personality:
    """The personality of one vehicle: the swarm's autopilot, as a plane for a fixed-wing
    vehicle when ``fixed_wing == "plane"``."""
    if kind == "fixed_wing" and fixed_wing == "plane":
        return FIXED_WING_PERSONALITIES[autopilot]
    return PERSONALITIES[autopilot]
