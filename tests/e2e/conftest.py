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
            options=options,
            setup=keep,
            on_event=handler,
        )


@contextlib.asynccontextmanager
async def other_gcs(swarm: Any) -> AsyncIterator[list[int]]:
    """A second ground station (as QGC or MAVProxy would be) on every vehicle's port: a GCS
    HEARTBEAT from system 255 twice per sim second while the block runs, so that a vehicle's
    GCS-loss failsafe does not fire once `run` has exited. Yields the heartbeats sent (one
    count in a list)."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
    sent = [0]
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(
        asyncio.DatagramProtocol, local_addr=("127.0.0.1", 0)
    )
    addrs = [(swarm.cfg.host, port) for port in swarm.ports.values()]

    async def beat() -> None:
        while True:
            frame = mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
            ).pack(mav)
            for a in addrs:
                transport.sendto(frame, a)
            sent[0] += 1
            await swarm.wait_sim_time(swarm.sim_time + 0.5, timeout=60.0)

    task = asyncio.create_task(beat())
    try:
        yield sent
    finally:
        transport.close()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
