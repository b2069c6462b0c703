"""Mission items as data: what a vehicle's mission, fence or rally list holds, independent of
how it travels (the mission protocol in :mod:`gcs_alliance.missionproto`)."""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

#: MAV_MISSION_TYPE values and their names
MISSION_TYPES = {0: "MISSION", 1: "FENCE", 2: "RALLY"}


def mission_type_name(mission_type: int) -> str:
    return MISSION_TYPES.get(mission_type, f"type {mission_type}")


@dataclass(frozen=True)
class Item:
    """One mission item as MISSION_ITEM_INT carries it: ``x``/``y`` degE7 for global frames,
    ``z`` metres (frame-relative), params as the command defines them."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0


# MAV_MISSION_RESULT values of ArduPilot's item checks
MAV_MISSION_INVALID_PARAM1 = 6
MAV_MISSION_INVALID_PARAM7 = 12
# MAV_CMD numbers whose param4 ArduPilot 4.7 lets be NaN ("unchanged yaw"): NAV_WAYPOINT,
# NAV_LOITER_UNLIM, NAV_LAND, NAV_TAKEOFF, NAV_VTOL_TAKEOFF; NAV_VTOL_LAND also its param3.
_NAN_PARAM4_OK = frozenset({16, 17, 21, 22, 84, 85})
_NAN_PARAM3_OK = frozenset({85})
# commands without a location (z may be anything): NAV_RETURN_TO_LAUNCH and the DO_/CONDITION_
# commands (>= 80 and not a NAV_ command with a location)
_NO_LOCATION = frozenset({20})


def ardupilot_item_refusal(item: Item) -> int | None:
    """The MAV_MISSION_RESULT ArduPilot 4.7 answers an upload of ``item`` with, or None if it
    takes it: NaN is allowed only in param4 of WAYPOINT, LOITER_UNLIM, LAND, TAKEOFF (and the
    VTOL ones), +-inf in no param, and z must be finite wherever the command has a location
    (recorded from ArduCopter 4.7 SITL; docs/mavlink.md, Scenario 1). Only the MISSION list is
    checked this way; fence and rally items carry no NaN."""
    params = (item.param1, item.param2, item.param3, item.param4)
    for k, value in enumerate(params):
        if math.isinf(value):
            return MAV_MISSION_INVALID_PARAM1 + k
        if math.isnan(value):
            allowed = (k == 3 and item.command in _NAN_PARAM4_OK) or (
                k == 2 and item.command in _NAN_PARAM3_OK
            )
            if not allowed:
                return MAV_MISSION_INVALID_PARAM1 + k
    if not math.isfinite(item.z) and item.command not in _NO_LOCATION:
        return MAV_MISSION_INVALID_PARAM7
    return None


def same_items(a: Sequence[Item], b: Sequence[Item]) -> bool:
    """Field-for-field equality, NaN equal to NaN (MAVLink's "default" param value)."""

    def f32(f: float) -> float | str:
        return "nan" if math.isnan(f) else float(struct.unpack("<f", struct.pack("<f", f))[0])

    def key(it: Item) -> tuple[Any, ...]:
        return tuple(
            f32(f) if isinstance(f, float) else f
            for f in (it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                      it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type)
        )  # fmt: skip

    return len(a) == len(b) and all(key(x) == key(y) for x, y in zip(a, b, strict=True))
