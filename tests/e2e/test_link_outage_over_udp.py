"""Issue 11, a whole link gone quiet (fleet/outage.py; docs/ground-station.md "Outages"), over
real UDP against the mock: five copters behind one shared port, the ground station's one link
to it through our proxy (tests/e2e/proxy.py), and the proxy cutting all its traffic both ways
for 60 s of sim time mid-mission (3 s of wall at 20x, longer than the run's 2 s ``lost_after_s``:
before outages, every vehicle was lost at once and the run ended "fleet lost").

The mission completes; no vehicle is declared lost (no ``vehicle_lost``, no ``life_lost``);
``outage_start`` and ``outage_end`` name the link and its five vehicles; the mission clock
stood still through the outage (both events at about the same mission time)."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest

from gcs_alliance.core.phases import Event
from gcs_alliance.errors import FleetError
from gcs_alliance.mission import load_mission
from gcs_alliance.mission.model import Failsafe
from gcs_alliance.orchestrator import fly_mission
from gcs_alliance.orchestrator.options import FlightOptions
from gcs_alliance.record.run import read_run
from sitl_mock import Swarm, SwarmConfig
from sitl_mock.config import LEAN_STREAM_RATES
from tests.e2e.conftest import FLIGHT_TIMEOUT_S, ROOT, SPEEDUP
from tests.e2e.proxy import VehicleProxy

pytestmark = [pytest.mark.network, pytest.mark.slow]

CUT_SIM_S = 60.0


async def _fly(out: Path) -> tuple[Any, VehicleProxy, dict[str, float]]:
    # the autopilots' own GCS-loss failsafe later than the cut: they hold on their setpoint
    # timeout meanwhile (ArduCopter brakes after GUID_TIMEOUT) and are still ours after it
    mission = load_mission(ROOT / "configs" / "copters_five.yaml")
    mission = mission.model_copy(update={"failsafe": Failsafe(on_gcs_loss="hold", timeout_s=120.0)})
    cfg = SwarmConfig.from_mission(
        mission,
        speedup=SPEEDUP,
        autopilot="ardupilot",
        base_port=0,
        shared_port=True,
        stream_rates=LEAN_STREAM_RATES,
    )
    cut: dict[str, float] = {}
    async with (
        asyncio.timeout(FLIGHT_TIMEOUT_S),
        Swarm(cfg) as swarm,
        VehicleProxy(swarm, mission.sysids[0]) as proxy,
    ):

        def on_event(e: Event) -> None:
            if e.kind == "task_started" and not cut:
                proxy.drop_for(CUT_SIM_S)
                cut["sim_t"] = swarm.sim_time

        options = FlightOptions(
            urls=(proxy.url,),
            out_dir=out,
            discover_timeout_s=20.0,
            climb_timeout_s=60.0,
            position_source="local",
            geodesy="flat",
            stale_after_s=1.5,
            lost_after_s=2.0,
        )
        result = await fly_mission(mission, options, on_event=on_event)
    return result, proxy, cut


def _events(out: Path) -> list[str]:
    """The run's outage, loss and life events so far (for a failure's message)."""
    kinds = ("outage", "lost", "life", "task")
    return [
        f"{e['time_s']:.1f} {e['message']}"
        for e in read_run(out).events
        if any(k in e["kind"] for k in kinds)
    ]


def test_a_link_gone_quiet_is_an_outage_and_the_mission_carries_on(tmp_path: Path) -> None:
    try:
        result, proxy, cut = asyncio.run(_fly(tmp_path))
    except FleetError as exc:
        raise AssertionError(f"{exc}; events: {_events(tmp_path)}") from exc
    assert cut, "no task started"
    s = result.summary
    assert result.completed and s["mission_completed"], s.get("failure")
    assert proxy.dropped > 0
    run = read_run(tmp_path)
    kinds = [e["kind"] for e in run.events]
    assert "vehicle_lost" not in kinds and "life_lost" not in kinds, [
        e for e in run.events if e["kind"] in ("vehicle_lost", "life_lost")
    ]
    start = next(e for e in run.events if e["kind"] == "outage_start")
    end = next(e for e in run.events if e["kind"] == "outage_end")
    port = proxy.url.rsplit(":", 1)[1]
    assert port in start["link"] and start["link"] == end["link"]
    assert sorted(start["sysids"]) == [1, 2, 3, 4, 5]
    # wall seconds of silence: the 3 s cut (at 20x), seen within the run's 2 s bounds
    assert 1.0 <= end["duration_s"] <= 30.0, end
    # the mission clock stood still through 60 s of sim time
    assert end["time_s"] - start["time_s"] < 2.0, (start, end)
    assert "outage_lost" not in kinds
