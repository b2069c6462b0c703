"""Autopilot personalities: ArduCopter and PX4 mode numbers and command behaviour.

Everything that differs between the two autopilots on the wire lives in one frozen
:class:`Personality`; the vehicle's protocol code asks it and never tests the autopilot's name.
Mode numbers are the real ones (docs/mavlink.md, Modes). The mock's flight code only knows a handful
of *behaviours* (hold, guided, auto, rtl, land, takeoff); each mode maps to one.

The ArduPilot personality is ArduCopter for every airframe: a fixed-wing vehicle keeps
ArduCopter's mode numbers and HEARTBEAT type QUADROTOR (clients would otherwise decode its modes
with ArduPlane's table), and only its dynamics (v_min > 0) differ. PX4 uses the same mode
numbers for every airframe, so its HEARTBEAT type follows the airframe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from types import MappingProxyType
from typing import Literal


class Behaviour(StrEnum):
    """What the vehicle's flight code does in a mode."""

    HOLD = "hold"  # hold position (manual modes too: the mock has no sticks)
    GUIDED = "guided"  # follow SET_POSITION_TARGET_* setpoints (GUIDED / OFFBOARD)
    AUTO = "auto"  # fly the uploaded mission
    RTL = "rtl"
    LAND = "land"
    TAKEOFF = "takeoff"


# MAV_RESULT
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED, IN_PROGRESS = 0, 1, 2, 3, 4, 5

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_FIXED_WING = 1
MAV_TYPE_QUADROTOR = 2


@dataclass(frozen=True)
class Mode:
    name: str
    custom_mode: int
    behaviour: Behaviour
    needs_position: bool = True


@dataclass(frozen=True)
class Personality:
    """One autopilot's conventions (see the module docstring)."""

    name: Literal["ardupilot", "px4"]
    autopilot: int
    modes: tuple[Mode, ...]
    default_mode: str
    guided_mode: str  # the mode in which setpoints are accepted
    auto_mode: str
    hold_mode: str
    land_mode: str
    rtl_mode: str
    takeoff_mode: str | None  # PX4 has a TAKEOFF mode; ArduCopter takes off in GUIDED
    mode_after_takeoff: str | None  # None: stay in the mode the takeoff was commanded in
    setpoint_timeout_s: float
    leaves_guided_on_timeout: bool  # PX4 leaves OFFBOARD; ArduCopter brakes and stays GUIDED
    refusal: int  # MAV_RESULT for a command refused in this state
    mission_starts_at: int  # ArduPilot: item 0 is home, flying starts at 1
    accepts_setpoint_frames: frozenset[int]
    rejects_force_bit: bool
    takeoff_param7_is_amsl: bool
    acks_set_mode_message: bool

    def mav_type(self, kind: str) -> int:
        if self.name == "px4" and kind == "fixed_wing":
            return MAV_TYPE_FIXED_WING
        return MAV_TYPE_QUADROTOR

    def mode(self, name: str) -> Mode:
        return _mode_index(self)[name]

    def mode_by_number(self, custom_mode: int) -> Mode | None:
        for m in self.modes:
            if m.custom_mode == custom_mode:
                return m
        return None

    def decode_set_mode(self, param2: float, param3: float) -> Mode | None:
        """The mode a DO_SET_MODE (p2 custom mode, p3 PX4 sub mode) asks for, or None."""
        if not (math.isfinite(param2) and math.isfinite(param3)):
            return None
        if self.name == "px4":
            main, sub = int(param2), int(param3)
            if main == 4 and sub == 0:
                sub = 3  # AUTO without a sub mode: PX4 goes to Hold (AUTO.LOITER)
            if main != 4:
                sub = 0
            return self.mode_by_number(px4_custom_mode(main, sub))
        return self.mode_by_number(int(param2))


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode = main << 16 | sub << 24 (docs/mavlink.md, Modes)."""
    return (main << 16) | (sub << 24)


_MODE_INDEX: dict[str, MappingProxyType[str, Mode]] = {}


def _mode_index(p: Personality) -> MappingProxyType[str, Mode]:
    idx = _MODE_INDEX.get(p.name)
    if idx is None:
        idx = MappingProxyType({m.name: m for m in p.modes})
        _MODE_INDEX[p.name] = idx
    return idx


B = Behaviour
ARDUCOPTER = Personality(
    name="ardupilot",
    autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=(
        Mode("STABILIZE", 0, B.HOLD, needs_position=False),
        Mode("ALT_HOLD", 2, B.HOLD, needs_position=False),
        Mode("AUTO", 3, B.AUTO),
        Mode("GUIDED", 4, B.GUIDED),
        Mode("LOITER", 5, B.HOLD),
        Mode("RTL", 6, B.RTL),
        Mode("LAND", 9, B.LAND, needs_position=False),
        Mode("BRAKE", 17, B.HOLD),
    ),
    default_mode="STABILIZE",
    guided_mode="GUIDED",
    auto_mode="AUTO",
    hold_mode="LOITER",
    land_mode="LAND",
    rtl_mode="RTL",
    takeoff_mode=None,
    mode_after_takeoff=None,
    setpoint_timeout_s=3.0,
    leaves_guided_on_timeout=False,
    refusal=FAILED,
    mission_starts_at=1,
    accepts_setpoint_frames=frozenset({1, 7, 8, 9}),
    rejects_force_bit=True,
    takeoff_param7_is_amsl=False,
    acks_set_mode_message=True,
)

PX4 = Personality(
    name="px4",
    autopilot=MAV_AUTOPILOT_PX4,
    modes=(
        Mode("MANUAL", px4_custom_mode(1), B.HOLD, needs_position=False),
        Mode("ALTCTL", px4_custom_mode(2), B.HOLD, needs_position=False),
        Mode("POSCTL", px4_custom_mode(3), B.HOLD),
        Mode("TAKEOFF", px4_custom_mode(4, 2), B.TAKEOFF),
        Mode("HOLD", px4_custom_mode(4, 3), B.HOLD),
        Mode("MISSION", px4_custom_mode(4, 4), B.AUTO),
        Mode("RTL", px4_custom_mode(4, 5), B.RTL),
        Mode("LAND", px4_custom_mode(4, 6), B.LAND, needs_position=False),
        Mode("OFFBOARD", px4_custom_mode(6), B.GUIDED),
        Mode("STABILIZED", px4_custom_mode(7), B.HOLD, needs_position=False),
    ),
    default_mode="HOLD",
    guided_mode="OFFBOARD",
    auto_mode="MISSION",
    hold_mode="HOLD",
    land_mode="LAND",
    rtl_mode="RTL",
    takeoff_mode="TAKEOFF",
    mode_after_takeoff="HOLD",
    setpoint_timeout_s=0.5,
    leaves_guided_on_timeout=True,
    refusal=DENIED,
    mission_starts_at=0,
    accepts_setpoint_frames=frozenset({1, 8}),
    rejects_force_bit=False,
    takeoff_param7_is_amsl=True,
    acks_set_mode_message=False,
)

PERSONALITIES: MappingProxyType[str, Personality] = MappingProxyType(
    {"ardupilot": ARDUCOPTER, "px4": PX4}
)
