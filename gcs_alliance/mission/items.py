"""Mission items as data: what a vehicle's mission, fence or rally list holds, independent of
how it travels (the mission protocol in :mod:`gcs_alliance.missionproto`)."""

from __future__ import annotations

from dataclasses import dataclass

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
