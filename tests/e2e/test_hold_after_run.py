"""The end of a `run` in hold against the mock's two personalities: 40 s of vehicle time after
the mission, every vehicle still hovers armed where it stopped, at its altitude (ArduPilot
GUIDED with a position-hold target, PX4 AUTO.LOITER; never LOITER), with the GCS-loss failsafe
on and another ground station's heartbeat going, as QGC's would. The mission is cut short
by its ``max_time_s``, so this is the incomplete-mission end; ``on_done: hold`` is the same
role (``orchestrator/flight.py``)."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs_alliance.mission import load_mission
from gcs_alliance.orchestrator import fly_mission
from gcs_alliance.orchestrator.options import FlightOptions
from sitl_mock import Swarm, SwarmConfig
from tests.e2e.conftest import FLIGHT_TIMEOUT_S, ROOT, SPEEDUP, gcs_heartbeats

pytestmark = [pytest.mark.network, pytest.mark.slow]

SMALL = ROOT / "tests" / "missionproto" / "small_mission.yaml"


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_on_done_hold_hovers_armed_for_40_vehicle_seconds(
    autopilot: str, tmp_path: Path
) -> None:
    m = load_mission(SMALL)
    flight = m.flight.model_copy(update={"on_done": "hold"})
    # the mission's GCS-loss failsafe stays on (3 s): the operator's ground station stays up
    # after `run` exits (gcs_heartbeats), so it must not fire
    assert m.failsafe is not None
    m = m.model_copy(update={"flight": flight, "max_time_s": 60.0})
    cfg = SwarmConfig.from_mission(m, speedup=SPEEDUP, autopilot=autopilot, base_port=0)
    async with asyncio.timeout(FLIGHT_TIMEOUT_S), Swarm(cfg) as swarm:
        urls = tuple(swarm.urls(s)["pymavlink"] for s in m.sysids)
        options = FlightOptions(
            urls=urls, out_dir=tmp_path, discover_timeout_s=20.0, climb_timeout_s=60.0
        )
        options = replace(options, position_source="local", geodesy="flat")
        said: list[str] = []
        async with gcs_heartbeats(swarm):
            result = await fly_mission(m, options, say=said.append)
            assert not result.completed and "vehicles: hold" in " ".join(said), said
            assert any("hold while a ground station's heartbeat reaches them" in x for x in said)
            await _still_holding(swarm, m, autopilot)


async def _still_holding(swarm: Swarm, m: Any, autopilot: str) -> None:
    """Each vehicle brakes from its speed (an orbit, a cruise) and settles; then 40 s of
    vehicle time in which none drifts 3 m, lands or leaves its hold mode."""
    t_stop = swarm.sim_time + 60.0
    while np.linalg.norm(swarm.true_state().velocities, axis=1).max() > 0.2:
        assert swarm.sim_time < t_stop, "the vehicles did not stop within 60 sim s"
        await swarm.wait_sim_time(swarm.sim_time + 0.5, timeout=60.0)
    settled = swarm.true_state().positions.copy()
    t_end = swarm.sim_time + 40.0
    worst = np.zeros(len(m.sysids))
    while swarm.sim_time < t_end:
        await swarm.wait_sim_time(min(t_end, swarm.sim_time + 1.0), timeout=60.0)
        here = swarm.true_state().positions
        worst = np.maximum(worst, np.linalg.norm(here - settled, axis=1))
    st = swarm.true_state()
    mode = "HOLD" if autopilot == "px4" else "GUIDED"
    assert list(st.modes) == [mode] * len(m.sysids)
    assert all(swarm.vehicle(s).armed for s in m.sysids)
    assert not any(swarm.counters(s)["gcs_failsafes"] for s in m.sysids)
    assert worst.max() < 3.0, f"drifted up to {worst.max():.1f} m while holding"
    assert np.all(-st.positions[:, 2] > 0.8 * m.flight.altitude_m)  # still in the air
