"""Issue 4: Ctrl-C (cancellation) or a fatal error mid-flight commands every vehicle to
hold/brake before the ground station exits."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from gcs_alliance.core.phases import Event
from gcs_alliance.orchestrator.flight import fly_mission
from gcs_alliance.orchestrator.options import FlightOptions
from gcs_alliance.record.run import read_run
from tests.e2e.conftest import SPEEDUP, paper

pytestmark = [pytest.mark.network]


@pytest.mark.parametrize(("autopilot", "brake"), [("ardupilot", "BRAKE"), ("px4", "HOLD")])
def test_cancelled_flight_brakes_every_vehicle(tmp_path: Path, autopilot: str, brake: str) -> None:
    from sitl_mock import Swarm, SwarmConfig

    mission = paper()

    said: list[str] = []

    async def scenario() -> tuple[tuple[str, ...], float]:
        cfg = SwarmConfig.from_mission(mission, speedup=SPEEDUP, autopilot=autopilot, base_port=0)
        async with asyncio.timeout(120), Swarm(cfg) as swarm:
            started = asyncio.Event()

            def on_event(e: Event) -> None:
                if e.kind == "mission_started":
                    started.set()

            urls = tuple(swarm.urls(s)["pymavlink"] for s in mission.sysids)
            options = FlightOptions(urls=urls, out_dir=tmp_path, position_source="local")
            flight = asyncio.ensure_future(
                fly_mission(mission, options, on_event=on_event, say=said.append)
            )
            waiter = asyncio.ensure_future(started.wait())
            await asyncio.wait({flight, waiter}, return_when=asyncio.FIRST_COMPLETED)
            assert started.is_set(), flight.exception() if flight.done() else "not started"
            t_cancel = swarm.sim_time
            await swarm.wait_sim_time(t_cancel + 10.0, timeout=10.0)  # 10 s of mission
            flight.cancel()  # what asyncio.run does on Ctrl-C
            with pytest.raises(asyncio.CancelledError):
                await flight
            return swarm.true_state().modes, t_cancel

    modes, _ = asyncio.run(scenario())
    assert modes == (brake,) * 5
    # Issue 12: what the stop commanded each vehicle, and the command to use next.
    stopped = [line for line in said if line.startswith("stopped:")]
    assert stopped == [f"stopped: vehicle {s}: commanded {brake}, now {brake}, armed" for s in
                       mission.sysids], said  # fmt: skip
    assert any("next: gcs-alliance fleet rtl udpout:127.0.0.1:" in x for x in said[-2:]), said
    # The run directory of the interrupted flight is readable: every step so far was flushed.
    run = read_run(tmp_path)
    assert run.time.size > 50
    assert any(e["kind"] == "mission_started" for e in run.events)


def test_fleet_that_goes_silent_is_a_one_line_error(tmp_path: Path) -> None:
    """Every vehicle dies mid-mission: the loop reports the lost fleet as itself (not wrapped
    in an exception group), so the CLI prints one line and exits 1. All quiet together, that
    is an outage first (docs/ground-station.md "Outages"), lost after its 3 s bound here."""
    from gcs_alliance.errors import FleetError

    def kill_all(swarm: object, e: Event) -> None:
        if e.kind == "mission_started":
            swarm.faults(None).set(die_at=swarm.sim_time + 5.0)  # type: ignore[attr-defined]

    from tests.e2e.conftest import fly_on_swarm

    with pytest.raises(FleetError) as info:
        asyncio.run(
            fly_on_swarm(
                paper(), tmp_path, on_event=kill_all, lost_after_s=2.0, outage_lost_after_s=3.0
            )
        )
    assert "every vehicle is lost (an outage of all links longer than 3 s)" in str(info.value)
