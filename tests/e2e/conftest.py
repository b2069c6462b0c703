"""End-to-end: the ground station against sitl_mock over real UDP on 127.0.0.1."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.cli.demo import fly_on_mock
from gcs_alliance.core.phases import Event
from gcs_alliance.mission import Mission, load_mission
from gcs_alliance.orchestrator.options import FlightOptions, FlightResult

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper_drones2022.yaml"
SPEEDUP = 20.0
FLIGHT_TIMEOUT_S = 240.0  # wall; the paper mission takes ~30-45 s at 20x


def paper() -> Mission:
    return load_mission(PAPER)


async def fly_on_swarm(
    mission: Mission,
    out: Path,
    *,
    autopilot: str = "ardupilot",
    fixed_wing: str = "copter",
    speedup: float = SPEEDUP,
    setup: Callable[[Any], None] | None = None,
    on_event: Callable[[Any, Event], None] | None = None,
    timeout_s: float = FLIGHT_TIMEOUT_S,
    **option_overrides: Any,
) -> tuple[FlightResult, Any]:
    """`demo`'s :func:`fly_on_mock` under a wall-clock bound (``timeout_s``), with
    test-friendly timeouts; ``on_event(swarm, event)`` sees the swarm so that it can inject
    faults mid-flight."""
    swarms: list[Any] = []

    def keep(swarm: Any) -> None:
        swarms.append(swarm)
        if setup is not None:
            setup(swarm)

    handler = None if on_event is None else (lambda e: on_event(swarms[0], e))
    options = FlightOptions(
        urls=(), out_dir=out, discover_timeout_s=20.0, climb_timeout_s=60.0, **option_overrides
    )
    async with asyncio.timeout(timeout_s):
        return await fly_on_mock(
            mission,
            out,
            speedup=speedup,
            autopilot=autopilot,
            fixed_wing=fixed_wing,
            options=options,
            setup=keep,
            on_event=handler,
        )


class _Discard(asyncio.DatagramProtocol):
    """The heartbeat socket's inbound side: the vehicles stream to it too; dropped."""


@contextlib.asynccontextmanager
async def gcs_heartbeats(swarm: Any) -> AsyncIterator[None]:
    """A ground station left running (an operator's GCS, `status`): a GCS HEARTBEAT (sysid 255,
    type 6) to every vehicle once per second of vehicle time, from its own socket, while the
    block runs. With it a GCS-loss failsafe does not fire once `run` has exited, as it would
    not on a real field where the operator's ground station stays up."""
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(_Discard, local_addr=("127.0.0.1", 0))
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)

    async def beat() -> None:
        while True:
            frame = bytes(hb.pack(mav))
            mav.seq = (mav.seq + 1) % 256
            for port in set(swarm.ports.values()):
                transport.sendto(frame, ("127.0.0.1", port))
            await swarm.wait_sim_time(swarm.sim_time + 1.0, timeout=60.0)

    task = asyncio.create_task(beat())  # awaited (cancelled) below, never left behind
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        transport.close()
