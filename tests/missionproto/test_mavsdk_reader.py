"""An independent reader: what our client uploaded, MAVSDK's mission_raw downloads back
identical (mission, fence and rally points), for every vehicle of the fleet."""

from __future__ import annotations

import asyncio

import pytest

from gcs_alliance.mission.items import Item, same_items
from gcs_alliance.missionproto.protocol import fallback_plans, upload_fleet

from .conftest import connected, held_by, mock_swarm, small_mission

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402

pytestmark = [pytest.mark.network, pytest.mark.mavsdk, pytest.mark.slow]


def from_mavsdk(items: list[object], mission_type: int) -> tuple[Item, ...]:
    out = []
    for it in items:
        d = vars(it)
        out.append(
            Item(
                d["seq"], d["frame"], d["command"], d["current"], d["autocontinue"],
                d["param1"], d["param2"], d["param3"], d["param4"], d["x"], d["y"], d["z"],
                mission_type,
            )
        )  # fmt: skip
    return tuple(out)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_mavsdk_mission_raw_agrees(autopilot: str) -> None:
    m = small_mission()
    async with mock_swarm(m, autopilot=autopilot, speedup=5.0) as swarm:
        async with connected(swarm) as net:
            plans = fallback_plans(net, m.sysids, m, geodesy="flat")
            async with asyncio.timeout(20):
                reports = await upload_fleet(net, plans)
            assert all(r.ok for r in reports.values())
        conf = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        for s in (1, 4):
            async with Mavsdk(conf) as sdk:
                async with asyncio.timeout(30):
                    await sdk.add_any_connection(swarm.urls(s)["mavsdk"])
                    system = await sdk.first_autopilot(timeout_s=15.0)
                    assert system is not None and await system.get_system_id() == s
                    mr = MissionRawAsync(system)
                    mission = from_mavsdk(await mr.download_mission(), 0)
                    fence = from_mavsdk(await mr.download_geofence(), 1)
                    rally = from_mavsdk(await mr.download_rallypoints(), 2)
            assert same_items(mission, held_by(swarm, s, 0, plans[s][0]))
            assert same_items(fence, plans[s][1])
            assert same_items(rally, plans[s][2])
