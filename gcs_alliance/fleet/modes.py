"""Flight-mode names from a HEARTBEAT's custom_mode, and back, per autopilot personality.

docs/mavlink.md "Modes": ArduPilot's custom_mode is the mode number of the vehicle's firmware
(ArduCopter for multirotors and anything not a fixed wing; ArduPlane for MAV_TYPE_FIXED_WING);
PX4's is ``main << 16 | sub << 24`` and DO_SET_MODE takes p2 = main, p3 = sub. Names are
upper-case; PX4's AUTO sub modes get their usual short names (``HOLD`` = AUTO.LOITER,
``MISSION``, ``TAKEOFF``, ``LAND``, ``RTL``).
"""

from __future__ import annotations

from typing import Literal

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_FIXED_WING = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

ARDUCOPTER_MODES: dict[int, str] = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE",
    16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS",
    21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID",
    26: "AUTOROTATE", 27: "AUTO_RTL",
}  # fmt: skip

ARDUPLANE_MODES: dict[int, str] = {
    0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 3: "TRAINING", 4: "ACRO", 5: "FBWA", 6: "FBWB",
    7: "CRUISE", 8: "AUTOTUNE", 10: "AUTO", 11: "RTL", 12: "LOITER", 13: "TAKEOFF",
    14: "AVOID_ADSB", 15: "GUIDED", 17: "QSTABILIZE", 18: "QHOVER", 19: "QLOITER",
    20: "QLAND", 21: "QRTL", 22: "QAUTOTUNE", 23: "QACRO", 24: "THERMAL",
}  # fmt: skip

# PX4 (main, sub) -> name; sub 0 = any sub mode of a main mode without sub modes.
PX4_MODES: dict[tuple[int, int], str] = {
    (1, 0): "MANUAL", (2, 0): "ALTCTL", (3, 0): "POSCTL", (5, 0): "ACRO", (6, 0): "OFFBOARD",
    (7, 0): "STABILIZED", (8, 0): "RATTITUDE", (4, 1): "READY", (4, 2): "TAKEOFF",
    (4, 3): "HOLD", (4, 4): "MISSION", (4, 5): "RTL", (4, 6): "LAND", (4, 8): "FOLLOW_ME",
    (4, 9): "PRECLAND",
}  # fmt: skip
_PX4_BY_NAME = {name: key for key, name in PX4_MODES.items()}


ModeRole = Literal["guided", "hold", "brake", "land", "rtl", "mission"]

#: The mode that plays each role, per autopilot (the orchestrator's vocabulary): ``guided``
#: accepts setpoints; ``hold`` stays put; ``brake`` stops as fast as it can, then holds.
#: ArduPilot's ``hold`` is GUIDED plus a position-only target at the vehicle's position and
#: altitude (``VehicleCommands.set_role_mode`` sends it): LOITER, ALT_HOLD and POSHOLD read the
#: pilot's throttle, and with no RC an ArduCopter descends in them at 2.5 m/s, lands and
#: disarms (docs/mavlink.md). Position targets have no guided timeout. PX4's is AUTO.LOITER.
#: Modes that need a pilot's sticks are never a role's mode (:data:`NEEDS_PILOT`).
ROLE_MODES: dict[int, dict[ModeRole, str]] = {
    MAV_AUTOPILOT_ARDUPILOTMEGA: {
        "guided": "GUIDED", "hold": "GUIDED", "brake": "BRAKE", "land": "LAND", "rtl": "RTL",
        "mission": "AUTO",
    },
    MAV_AUTOPILOT_PX4: {
        "guided": "OFFBOARD", "hold": "HOLD", "brake": "HOLD", "land": "LAND", "rtl": "RTL",
        "mission": "MISSION",
    },
}  # fmt: skip

#: ArduPlane (a fixed wing on ArduPilot) plays the roles with its own modes: it cannot stop, so
#: ``hold`` and ``brake`` are LOITER (it circles the point where it entered at WP_LOITER_RAD and
#: holds its altitude with no RC, docs/mavlink.md); it has no LAND mode (a plane lands by a
#: mission's landing sequence), so ``land`` is RTL, which circles home at its RTL altitude.
ARDUPLANE_ROLE_MODES: dict[ModeRole, str] = {
    "guided": "GUIDED", "hold": "LOITER", "brake": "LOITER", "land": "RTL", "rtl": "RTL",
    "mission": "AUTO",
}  # fmt: skip


#: ArduCopter modes that read the pilot's throttle: not a hold without RC.
NEEDS_PILOT: frozenset[str] = frozenset({"LOITER", "ALT_HOLD", "POSHOLD", "STABILIZE", "ACRO"})

#: Roles whose ArduPilot mode is GUIDED with a position-hold target sent after the switch.
HOLD_TARGET_ROLES: frozenset[str] = frozenset({"hold"})


def role_mode(autopilot: int, role: ModeRole, mav_type: int = 0) -> str:
    """The mode name for a role (``role_mode(PX4, "guided") == "OFFBOARD"``); an ArduPilot
    ``mav_type`` of MAV_TYPE_FIXED_WING takes ArduPlane's (:data:`ARDUPLANE_ROLE_MODES`)."""
    try:
        if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA and mav_type == MAV_TYPE_FIXED_WING:
            return ARDUPLANE_ROLE_MODES[role]
        return ROLE_MODES[autopilot][role]
    except KeyError:
        raise ValueError(f"no {role!r} mode known for autopilot {autopilot}") from None


def _ardupilot_table(mav_type: int) -> dict[int, str]:
    return ARDUPLANE_MODES if mav_type == MAV_TYPE_FIXED_WING else ARDUCOPTER_MODES


def mode_name(autopilot: int, mav_type: int, custom_mode: int) -> str:
    """The mode's name, or ``"MODE(<n>)"`` for a number we do not know."""
    if autopilot == MAV_AUTOPILOT_PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        name = PX4_MODES.get((main, sub)) or PX4_MODES.get((main, 0))
        return name if name is not None else f"MODE(0x{custom_mode:08X})"
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return _ardupilot_table(mav_type).get(custom_mode, f"MODE({custom_mode})")
    return f"MODE({custom_mode})"


def mode_request(autopilot: int, mav_type: int, name: str) -> tuple[int, int]:
    """``(p2, p3)`` of MAV_CMD_DO_SET_MODE for a mode name; ValueError listing the names the
    autopilot has if it is unknown."""
    wanted = name.strip().upper()
    if autopilot == MAV_AUTOPILOT_PX4:
        if wanted in _PX4_BY_NAME:
            return _PX4_BY_NAME[wanted]
        known = sorted(_PX4_BY_NAME)
    elif autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        table = _ardupilot_table(mav_type)
        for number, mode in table.items():
            if mode == wanted:
                return number, 0
        known = sorted(table.values())
    else:
        raise ValueError(f"autopilot {autopilot} has no known mode names (only ArduPilot, PX4)")
    raise ValueError(f"unknown mode {name!r}; known: {', '.join(known)}")


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's HEARTBEAT custom_mode for a (main, sub) pair."""
    return (main << 16) | (sub << 24)


def autopilot_name(autopilot: int) -> str:
    return {MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot", MAV_AUTOPILOT_PX4: "PX4"}.get(
        autopilot, f"autopilot {autopilot}"
    )
