"""A flight on the mock swarm with the operator's seat attached, and ``status --ui`` with a
client of its map, for the UI tests."""

from __future__ import annotations

import asyncio
import io
import json
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import httpx2 as httpx

from gcs_alliance.cli.demo import fly_on_mock
from gcs_alliance.cli.main import build_parser
from gcs_alliance.cli.status import run_status
from gcs_alliance.core.phases import Event
from gcs_alliance.mission import Mission
from gcs_alliance.orchestrator.operator import Operator
from gcs_alliance.orchestrator.options import FlightOptions, FlightResult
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


def status_args(*argv: str) -> Any:
    return build_parser("status").parse_args(["status", *argv])


async def sse(response: httpx.Response) -> AsyncIterator[dict[str, Any]]:
    """The messages of a Server-Sent Events stream, as the page parses them."""
    buf = ""
    async for chunk in response.aiter_text():
        buf += chunk
        while "\n\n" in buf:
            msg, buf = buf.split("\n\n", 1)
            if msg.startswith("data: "):
                yield json.loads(msg[6:])


@asynccontextmanager
async def status_map(*argv: str) -> AsyncIterator[httpx.AsyncClient]:
    """``status URL... --ui --ui-port 0`` in this event loop; a client of its map. On exit
    the command is stopped (what Ctrl-C does) and must return 0."""
    url: list[str] = []
    announced = asyncio.Event()

    def announce(text: str) -> None:
        url.append(text.split("map at ", 1)[1].split()[0])
        announced.set()

    stop = asyncio.Event()
    args = status_args(*argv, "--ui", "--ui-port", "0")
    task = asyncio.create_task(run_status(args, io.StringIO(), announce=announce, stop=stop))
    try:
        async with asyncio.timeout(60):
            waiter = asyncio.create_task(announced.wait())
            await asyncio.wait({task, waiter}, return_when=asyncio.FIRST_COMPLETED)
            waiter.cancel()
        assert url, f"the map was not announced ({task.result() if task.done() else 'running'})"
        async with httpx.AsyncClient(base_url=url[0], timeout=60) as client:
            yield client
        stop.set()
        async with asyncio.timeout(60):
            assert await task == 0
    finally:
        task.cancel()
