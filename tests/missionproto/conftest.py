"""Helpers for the mission-protocol tests: a mock swarm built from a small mission file and a
Network connected to every vehicle, all on loopback with ephemeral ports."""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import AsyncIterator, Sequence
from pathlib import Path

from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.mission import Mission, load_mission
from gcs_alliance.mission.items import Item
from sitl_mock import Swarm, SwarmConfig
from sitl_mock.ap_missions import normalised
from sitl_mock.missions import MissionItem

HERE = Path(__file__).parent
SMALL = HERE / "small_mission.yaml"


def small_mission() -> Mission:
    return load_mission(SMALL)


@contextlib.asynccontextmanager
async def mock_swarm(
    mission: Mission | None = None, *, autopilot: str = "ardupilot", speedup: float = 10.0
) -> AsyncIterator[Swarm]:
    cfg = SwarmConfig.from_mission(
        mission or small_mission(), speedup=speedup, autopilot=autopilot, base_port=0, seed=3
    )
    async with Swarm(cfg) as swarm:
        yield swarm


@contextlib.asynccontextmanager
async def connected(swarm: Swarm, **config: object) -> AsyncIterator[Network]:
    # our HEARTBEAT once per second of vehicle time, as the ArduCopter recordings' ground
    # station sent it: ArduPilot's GCS-failsafe timer counts heartbeats only (docs/mavlink.md)
    config.setdefault(
        "heartbeat_hz", swarm.cfg.speedup if math.isfinite(swarm.cfg.speedup) else 50.0
    )
    cfg = NetworkConfig(request_telemetry=False, **config)  # type: ignore[arg-type]
    async with Network(cfg) as net:
        for key in swarm.keys:
            await net.add_link(swarm.urls(key)["pymavlink"])
        await net.wait_vehicles(list(swarm.keys), timeout=5.0)
        yield net


def held_by(swarm: Swarm, sysid: int, mission_type: int, items: Sequence[Item]) -> tuple[Item, ...]:
    """What vehicle ``sysid`` holds after ``items`` were uploaded: as sent on PX4; on ArduPilot
    the mission list has the vehicle's home as item 0 and items normalised as ArduCopter stores
    them (docs/mavlink.md, Scenario 1)."""
    v = swarm.vehicle(sysid)
    if v.p.name != "ardupilot" or mission_type != 0 or not items:
        return tuple(items)
    mine = [v.home_item(), *(normalised(ms_item(it)) for it in items[1:])]
    return tuple(Item(**dataclasses.asdict(it)) for it in mine)


def ms_item(it: Item) -> MissionItem:
    return MissionItem(**dataclasses.asdict(it))
