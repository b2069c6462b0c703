"""Issue 10 acceptance: a geofenced mission against the mock's ArduPilot personality with its
default FENCE_RADIUS (150 m, as ArduCopter SITL): the vehicles fly well beyond 150 m from home
and no circle fence fires, because the ground station sets FENCE_TYPE to the polygon and the
ceiling only; every fence parameter the vehicles hold equals what was set (the ground station
reads each back and fails the vehicle otherwise; here the vehicles' own values are checked
too)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.mission import Mission
from gcs_alliance.mission.model import Geofence
from gcs_alliance.missionproto.protocol import failsafe_params
from gcs_alliance.orchestrator.flight import fly_mission
from gcs_alliance.record.run import read_run
from sitl_mock import Swarm, SwarmConfig
from sitl_mock.params import PARAM_TABLES
from tests.e2e.conftest import gcs_heartbeats
from tests.e2e.test_copters import FLIGHT_TIMEOUT_S, SPEEDUP, copters, flight_options

pytestmark = [pytest.mark.network, pytest.mark.slow]

DEFAULT_FENCE_RADIUS_M = 150.0  # ArduCopter SITL's FENCE_RADIUS, the mock's default


def fenced() -> Mission:
    fence = Geofence(
        polygon_m=((-150.0, -150.0), (-150.0, 650.0), (650.0, 650.0), (650.0, -150.0)),
        max_altitude_m=80.0,
    )
    return copters().model_copy(update={"geofence": fence})


def test_geofenced_copters_never_breach_the_default_circle(tmp_path: Path) -> None:
    mission = fenced()
    asyncio.run(_fly(mission, tmp_path / "run"))


async def _fly(mission: Mission, out: Path) -> None:
    cfg = SwarmConfig.from_mission(mission, speedup=SPEEDUP, autopilot="ardupilot", base_port=0)
    async with asyncio.timeout(FLIGHT_TIMEOUT_S), Swarm(cfg) as swarm:
        options = flight_options(swarm, mission, out)
        async with gcs_heartbeats(swarm):
            result = await fly_mission(mission, options)
        assert result.completed and result.summary["mission_completed"]
        wanted = {
            p.name: p.value for p in failsafe_params(mission, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
        }
        assert wanted["FENCE_TYPE"] == 5  # max altitude + polygon, no circle
        by_name = {p.name: p for p in PARAM_TABLES["ardupilot"]}
        for s in mission.sysids:
            v = swarm.vehicle(s)
            assert v.counters["fence_breaches"] == 0, s
            assert not [t for t in v.statustexts if "fence" in t.lower()], v.statustexts
            for name, value in wanted.items():
                spec = by_name[name]
                assert v.params.values[spec.key] * spec.scale == pytest.approx(value), (s, name)
            assert v.params.values["fence_radius"] == DEFAULT_FENCE_RADIUS_M
    # the test can fail: every vehicle went well outside the 150 m circle about its home
    run = read_run(result.run_dir)
    north, east = run.vcol("north_m"), run.vcol("east_m")
    out_m = np.hypot(north - north[0], east - east[0]).max(axis=0)
    assert np.all(out_m > DEFAULT_FENCE_RADIUS_M + 100.0), out_m
