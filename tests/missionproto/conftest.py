"""Helpers for the mission-protocol tests: a mock swarm built from a small mission file and a
Network connected to every vehicle, all on loopback with ephemeral ports."""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator
from pathlib import Path

from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.mission import Mission, load_mission
from sitl_mock import Swarm, SwarmConfig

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
    cfg = NetworkConfig(request_telemetry=False, **config)  # type: ignore[arg-type]
    async with Network(cfg) as net:
        for key in swarm.keys:
            await net.add_link(swarm.urls(key)["pymavlink"])
        await net.wait_vehicles(list(swarm.keys), timeout=5.0)
        yield net
