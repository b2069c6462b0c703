"""A flight on the mock swarm with the operator's seat attached, for the UI tests."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gcs_alliance.cli.demo import fly_on_mock
from gcs_alliance.core.phases import Event
from gcs_alliance.mission import Mission
from gcs_alliance.orchestrator.flight import FlightOptions, FlightResult
from gcs_alliance.orchestrator.operator import Operator
from tests.e2e.conftest import FLIGHT_TIMEOUT_S, SPEEDUP

WAIT_S = 120.0  # wall, generous for a busy 2-core machine


class Seat:
    """The flight's operator, swarm and events, with waits on what happened."""

    def __init__(self, mission: Mission) -> None:
        self.operator = Operator(mission)
        self.swarm: Any = None
        self.events: list[Event] = []
        self._changed = asyncio.Event()

    def on_event(self, e: Event) -> None:
        self.operator.on_event(e)
        self.events.append(e)
        self._changed.set()

    def count(self, kind: str) -> int:
        return sum(e.kind == kind for e in self.events)

    async def wait_for(self, ok: Callable[[], bool], timeout: float = WAIT_S) -> None:
        async with asyncio.timeout(timeout):
            while not ok():
                self._changed.clear()
                await self._changed.wait()

    def modes(self) -> dict[int, str]:
        return {k: self.swarm.vehicle(k).mode.name for k in self.operator.mission.sysids}


async def fly_seated(
    seat: Seat, mission: Mission, out: Path, speedup: float = SPEEDUP
) -> FlightResult:
    def keep(swarm: Any) -> None:
        seat.swarm = swarm

    options = FlightOptions(urls=(), out_dir=out, discover_timeout_s=20.0, climb_timeout_s=60.0)
    async with asyncio.timeout(FLIGHT_TIMEOUT_S):
        result, _ = await fly_on_mock(
            mission,
            out,
            speedup=speedup,
            autopilot="ardupilot",
            options=options,
            setup=keep,
            on_event=seat.on_event,
            on_loop=seat.operator.attach,
        )
    return result
