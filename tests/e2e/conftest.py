"""End-to-end: the ground station against sitl_mock over real UDP on 127.0.0.1."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path

from gcs_alliance.core.phases import Event
from gcs_alliance.mission import Mission, load_mission
from gcs_alliance.orchestrator.flight import FlightOptions, FlightResult, fly_mission

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper_drones2022.yaml"
SPEEDUP = 20.0
FLIGHT_TIMEOUT_S = 240.0  # wall; the paper mission takes ~45 s at 20x


def paper() -> Mission:
    return load_mission(PAPER)


async def fly_on_swarm(
    mission: Mission,
    out: Path,
    *,
    autopilot: str = "ardupilot",
    speedup: float = SPEEDUP,
    setup: Callable[[object], None] | None = None,
    on_event: Callable[[object, Event], None] | None = None,
    **option_overrides: object,
) -> tuple[FlightResult, object]:
    """Start a mock swarm for ``mission``, fly it, stop the swarm; returns (result, swarm).
    ``setup(swarm)`` runs before the flight (faults); ``on_event(swarm, event)`` on events."""
    from sitl_mock import Swarm, SwarmConfig

    cfg = SwarmConfig.from_mission(mission, speedup=speedup, autopilot=autopilot, base_port=0)
    async with asyncio.timeout(FLIGHT_TIMEOUT_S), Swarm(cfg) as swarm:
        if setup is not None:
            setup(swarm)
        urls = tuple(swarm.urls(s)["pymavlink"] for s in mission.sysids)
        options = FlightOptions(
            urls=urls,
            out_dir=out,
            position_source="local",
            discover_timeout_s=20.0,
            climb_timeout_s=60.0,
            **option_overrides,  # type: ignore[arg-type]
        )
        handler = None if on_event is None else (lambda e: on_event(swarm, e))
        result = await fly_mission(mission, options, on_event=handler)
    return result, swarm
