"""Mission items as ArduPilot checks them: the NaN rule recorded from ArduCopter 4.7, and every
item the fallback routes produce passes it."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from gcs_alliance.mission.fallback import fallback_routes, vehicle_items
from gcs_alliance.mission.items import Item, ardupilot_item_refusal
from gcs_alliance.mission.load import load_mission

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
NAV = {"WAYPOINT": 16, "LOITER_UNLIM": 17, "LOITER_TURNS": 18, "LOITER_TIME": 19, "RTL": 20,
       "LAND": 21, "TAKEOFF": 22}  # fmt: skip

# The recorded matrix (2-item uploads, one field NaN): the MISSION_ACK type per cell.
RECORDED = {
    "WAYPOINT": (6, 7, 8, 0, 12),
    "LOITER_UNLIM": (6, 7, 8, 0, 12),
    "LOITER_TURNS": (6, 7, 8, 9, 12),
    "LOITER_TIME": (6, 7, 8, 9, 12),
    "RTL": (6, 7, 8, 9, 0),
    "LAND": (6, 7, 8, 0, 12),
    "TAKEOFF": (6, 7, 8, 0, 12),
}


def _item(command: int) -> Item:
    return Item(1, 6, command, 0, 1, 0.0, 0.0, 0.0, 0.0, -353632610, 1491652299, 30.0)


def _with(item: Item, field: str, value: float) -> Item:
    changes: dict[str, Any] = {field: value}
    return replace(item, **changes)


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_nan_rule_matches_the_recording(name: str) -> None:
    base = _item(NAV[name])
    assert ardupilot_item_refusal(base) is None  # all finite: accepted
    fields = ("param1", "param2", "param3", "param4", "z")
    got = [ardupilot_item_refusal(_with(base, f, math.nan)) or 0 for f in fields]
    assert tuple(got) == RECORDED[name]


def test_infinity_is_refused_in_every_param() -> None:
    base = _item(NAV["WAYPOINT"])
    got = [ardupilot_item_refusal(_with(base, f"param{k}", math.inf)) for k in (1, 2, 3, 4)]
    assert got == [6, 7, 8, 9]


@pytest.mark.parametrize("config", ["paper_drones2022.yaml", "swarm30.yaml"])
def test_fallback_items_are_all_accepted_by_ardupilot(config: str) -> None:
    mission = load_mission(CONFIGS / config)
    refused = []
    for sysid, route in fallback_routes(mission).items():
        for mission_type, items in vehicle_items(mission, route, home_item=True).items():
            for it in items:
                why = ardupilot_item_refusal(it)
                if why is not None:
                    refused.append((sysid, mission_type, it.seq, it.command, why))
    assert refused == []
