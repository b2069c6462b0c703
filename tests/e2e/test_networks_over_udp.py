"""A mission on two MAVLink networks of 20 vehicles each (sysids 1..20 on both) flown end to end
over UDP against the mock, one shared port per network (issue 13)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from gcs_alliance.mission.generate import generate
from gcs_alliance.mission.load import parse_mission
from gcs_alliance.orchestrator.flight import fly_mission
from gcs_alliance.orchestrator.options import FlightOptions
from gcs_alliance.record.run import read_run
from sitl_mock import Swarm, SwarmConfig
from sitl_mock.config import LEAN_STREAM_RATES

# ~290 s of vehicle time (the final 40-vehicle grid takes ~160 s to settle). The telemetry is
# what costs: 40 vehicles at 10 Hz of position (a 5 Hz control loop) with the mock's other
# streams off but the heartbeat, SYS_STATUS and GPS_RAW_INT are ~500 frames per vehicle
# second, ~2500 frames/s at 5x: ~1 min of wall on an idle machine; the bound is for a machine
# loaded 10-fold
pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(900)]
FLIGHT_TIMEOUT_S = 800.0
SPEEDUP = 5.0


async def test_two_networks_of_twenty_fly_the_mission(tmp_path: Path) -> None:
    doc = generate(40, 2, ahead_m=100.0, task_s=10.0, settle_s=10.0, tolerance_m=10.0)
    doc["control"]["rate_hz"] = 5.0
    mission = parse_mission(doc, "generated")
    assert [v.sysid for v in mission.fleet] == [*range(1, 21), *range(1, 21)]
    cfg = SwarmConfig.from_mission(
        mission, speedup=SPEEDUP, base_port=0, stream_rates=LEAN_STREAM_RATES
    )
    async with asyncio.timeout(FLIGHT_TIMEOUT_S), Swarm(cfg) as swarm:
        nets = tuple((n["name"], (n["pymavlink"],)) for n in swarm.network_urls())
        options = FlightOptions(
            urls=(),
            networks=nets,
            out_dir=tmp_path,
            discover_timeout_s=60.0,
            # mock and ground station share this process: on a loaded machine a stall of a
            # few wall seconds would make every link "lost" by its receive times (wall), though
            # no vehicle time passed; vehicle-time loss (vehicle_lost_after_s) still applies
            stale_after_s=30.0,
            lost_after_s=60.0,
            position_source="local",
            geodesy="flat",
        )
        result = await fly_mission(mission, options)
    s = result.summary
    assert result.completed, s.get("failure")
    # each network's port carried its own 20 vehicles: two ports, 20 vehicles on each
    ports = {swarm.ports[k] for k in swarm.keys}
    assert len(ports) == 2
    accepted = {k: swarm.counters(k)["setpoints_accepted"] for k in swarm.keys}
    assert all(n > 100 for n in accepted.values()), accepted  # every vehicle was flown
    assert s["gcs"]["dropped"]["rx_unknown"] == 0  # no frame from a vehicle not in the fleet
    assert s["min_separation_m"] > mission.parameters.d_wing_m
    # the record names each vehicle by id, network and label
    run = read_run(tmp_path)
    assert run.meta["sysids"] == [*range(1, 21), *range(1001, 1021)]
    assert run.meta["networks"] == ["net1"] * 20 + ["net2"] * 20
    assert run.labels[0] == "net1/1" and run.labels[-1] == "net2/20"
    # where the ground station saw each vehicle is where the mock has it
    st = swarm.true_state()
    last = run.vehicles[-1]
    for row, key in enumerate(mission.ids):
        i = st.index(key)
        np.testing.assert_allclose(last[row, :2], st.positions[i, :2], atol=60.0)
    events = [json.loads(ln) for ln in (tmp_path / "events.jsonl").read_text().splitlines()]
    named = [e for e in events if "sysid" in e and e["sysid"] >= 1000]
    assert all(e["network"] == "net2" and e["vehicle"].startswith("net2/") for e in named)
    # each vehicle's life under its own id (sysids 1..20 on both networks): all 40 vehicles
    # in formation, net2's as 1001..1020, each with its own label
    flown = [e for e in events if e["kind"] == "life_in_formation"]
    assert {e["sysid"] for e in flown} == set(run.meta["sysids"]), flown
    assert all(e["vehicle"] == run.labels[run.meta["sysids"].index(e["sysid"])] for e in flown)
