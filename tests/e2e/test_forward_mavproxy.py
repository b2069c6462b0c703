"""``run --forward URL`` (issue 12, item 5) with the real MAVProxy: connected through the
ground station's forward while the paper mission flies on the mock, it sees all five vehicles,
and its ``mode RTL`` on one of them reaches that vehicle (the mock's vehicle switches to RTL, and
the ground station's life cycle reports it as having left the formation),
while the others fly on in GUIDED."""

from __future__ import annotations

import asyncio
import re
from pathlib import Path

import pytest

from gcs_alliance.core.phases import Event
from gcs_alliance.orchestrator.flight import fly_mission
from gcs_alliance.orchestrator.options import FlightOptions
from sitl_mock import Swarm, SwarmConfig
from tests.e2e.conftest import paper
from tests.sitl.test_mavproxy import read_until, start_mavproxy

pytestmark = [pytest.mark.network, pytest.mark.mavproxy, pytest.mark.slow]

TARGET = 3
#: half the other e2e tests' speedup: the mission (~800 vehicle s) then lasts minutes of wall
#: time, however long MAVProxy takes to start on a loaded machine
SPEEDUP = 10.0


async def test_mavproxy_through_forward_sees_five_vehicles_and_its_rtl_reaches_one(
    tmp_path: Path,
) -> None:
    mission = paper()
    cfg = SwarmConfig.from_mission(mission, speedup=SPEEDUP, autopilot="ardupilot", base_port=0)
    said: list[str] = []
    forwarding = asyncio.Event()
    started = asyncio.Event()
    left: list[Event] = []  # the life cycle's life_left events

    def say(line: str) -> None:
        said.append(line)
        if line.startswith("forwarding"):
            forwarding.set()

    def on_event(e: Event) -> None:
        if e.kind == "mission_started":
            started.set()
        if e.kind == "life_left":
            left.append(e)

    log: list[str] = []
    async with asyncio.timeout(240), Swarm(cfg) as swarm:
        urls = tuple(swarm.urls(s)["pymavlink"] for s in mission.sysids)
        options = FlightOptions(
            urls=urls,
            out_dir=tmp_path / "run",
            position_source="local",
            discover_timeout_s=30.0,
            climb_timeout_s=60.0,
            forward=("udpin:127.0.0.1:0",),
        )
        flight = asyncio.ensure_future(fly_mission(mission, options, say=say, on_event=on_event))
        proc = None
        try:
            await asyncio.wait_for(forwarding.wait(), 60)
            line = next(x for x in said if x.startswith("forwarding"))
            m = re.search(r"from 127\.0\.0\.1:(\d+)", line)
            assert m, line
            proc = await start_mavproxy(
                tmp_path,
                f"udpout:127.0.0.1:{m.group(1)}",
                f"--target-system={TARGET}",
                "--source-system=254",  # not the ground station's 255
            )
            assert proc.stdin is not None and proc.stdout is not None
            seen: set[int] = set()
            async with asyncio.timeout(90):
                while len(seen) < 5:
                    hit = await read_until(proc.stdout, r"Detected vehicle (\d+):1 on link", log)
                    seen.add(int(hit.group(1)))
            assert seen == set(mission.sysids)
            await asyncio.wait_for(started.wait(), 120)
            assert not flight.done(), flight.exception() if flight.done() else ""
            assert swarm.vehicle(TARGET).mode.name == "GUIDED"
            proc.stdin.write(b"mode RTL\n")
            await proc.stdin.drain()
            t0 = swarm.sim_time
            while swarm.vehicle(TARGET).mode.name != "RTL":
                assert swarm.sim_time - t0 < 30.0, "MAVProxy's mode RTL did not reach it"
                await swarm.wait_sim_time(swarm.sim_time + 0.5, timeout=30.0)
            others = [swarm.vehicle(s).mode.name for s in mission.sysids if s != TARGET]
            assert others == ["GUIDED"] * 4
            async with asyncio.timeout(30):
                await read_until(proc.stdout, r"RTL", log)  # its own vehicle's heartbeat shows it
            # the ground station's life cycle saw it leave the formation (issue 12, item 5)
            t1 = swarm.sim_time
            while not left:
                assert swarm.sim_time - t1 < 30.0, "no life_left event for the RTL vehicle"
                await swarm.wait_sim_time(swarm.sim_time + 0.5, timeout=30.0)
            assert [(e.data["sysid"], e.data["reason"]) for e in left] == [
                (TARGET, "mode changed to RTL")
            ]
        finally:
            flight.cancel()  # what Ctrl-C does; the flight brakes every vehicle first
            await asyncio.wait([flight], timeout=60)
            if proc is not None and proc.returncode is None:
                proc.kill()
                async with asyncio.timeout(10):
                    await proc.wait()
    assert not any("Traceback" in line for line in log), "".join(log)
