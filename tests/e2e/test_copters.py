"""Issue 10 item 6: the multirotor reference mission (configs/copters_five.yaml) flown over
MAVLink on the mock's ArduPilot and PX4 personalities meets `simulate`'s numbers; after the
mission, with `on_done: hold`, every vehicle still hovers armed at its altitude 40 s of
vehicle time later."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs_alliance.mission import Mission, load_mission
from gcs_alliance.orchestrator.flight import fly_mission
from gcs_alliance.orchestrator.options import FlightOptions, FlightResult
from gcs_alliance.sim.engine import simulate
from sitl_mock import Swarm, SwarmConfig
from tests.e2e.conftest import ROOT, assert_agrees_with_simulate, gcs_heartbeats

pytestmark = [pytest.mark.network, pytest.mark.slow]

COPTERS = ROOT / "configs" / "copters_five.yaml"
SPEEDUP = 20.0  # ~190 s of mission + take-off + 40 s of hold: ~15 s of wall time each
FLIGHT_TIMEOUT_S = 480.0  # wall, generous for a loaded machine (as tests/e2e/conftest.py)
HOLD_S = 40.0  # vehicle time after the mission completes (issue 10, acceptance)
ALTITUDE_TOLERANCE_M = 3.0
# Tolerances of the comparison with simulate: the events' as tests/e2e/test_paper_over_udp.py;
# positions within that same time at cruise speed (5 m/s; the paper's 15 m is ~1.2 s at
# 12.5 m/s; measured here: a median of 6 m, the link's lag of ~1.3 s flown at 5 m/s).
EVENT_TIME_TOLERANCE_S = 2.0
MEDIAN_DEVIATION_M = EVENT_TIME_TOLERANCE_S * 5.0
MAX_DEVIATION_M = 80.0


@dataclass
class CopterFlight:
    result: FlightResult
    done_at_s: float  # the mock's sim time when the ground station finished
    after_hold: Any  # the mock's TrueState HOLD_S later


def copters() -> Mission:
    return load_mission(COPTERS)


def flight_options(swarm: Swarm, mission: Mission, out: Path) -> FlightOptions:
    """`run`'s options against the swarm, with test-friendly timeouts (local positions)."""
    return FlightOptions(
        urls=tuple(swarm.urls(s)["pymavlink"] for s in mission.sysids),
        out_dir=out,
        discover_timeout_s=20.0,
        climb_timeout_s=60.0,
        position_source="local",
        geodesy="flat",
    )


async def _fly_and_hold(mission: Mission, out: Path, autopilot: str) -> CopterFlight:
    """As demo's fly_on_mock, but the swarm stays up after the flight for the hold check."""
    cfg = SwarmConfig.from_mission(mission, speedup=SPEEDUP, autopilot=autopilot, base_port=0)
    async with asyncio.timeout(FLIGHT_TIMEOUT_S), Swarm(cfg) as swarm:
        options = flight_options(swarm, mission, out)
        # The operator's ground station stays up after `run` (gcs_heartbeats): realistic, and
        # what keeps a GCS-loss failsafe, where one is set, from taking the vehicles over.
        async with gcs_heartbeats(swarm):
            result = await fly_mission(mission, options)
            done_at = swarm.sim_time
            await swarm.wait_sim_time(done_at + HOLD_S, timeout=FLIGHT_TIMEOUT_S)
        return CopterFlight(result, done_at, swarm.true_state())


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def flight(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp(request.param) / "run"
    return asyncio.run(_fly_and_hold(copters(), out, request.param))


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("sim") / "run"
    summary: dict[str, Any] = simulate(copters(), out)
    return summary


def test_the_mission_file_is_a_multirotor_mission() -> None:
    m = copters()
    assert len(m.fleet) == 5 and all(v.kind == "multirotor" for v in m.fleet)
    assert all(o.task.kind == "hold" for o in m.objectives)
    p = m.parameters
    assert p.v_max_mps <= 10 and p.d_wing_m <= 2
    assert p.d_expect_m >= p.d_wing_m + p.v_max_mps**2 / p.u_max_mps2 + 2 * p.v_max_mps * p.dt_s
    assert max(np.hypot(*o.position_m) for o in m.objectives) < 1000


def test_simulate_completes(sim: dict[str, Any]) -> None:
    assert sim["mission_completed"]
    assert sim["alliance_count_sequence"] == [1, 2, 1]
    assert sim["min_separation_m"] > copters().parameters.d_wing_m


def test_mission_meets_simulates_numbers(flight: CopterFlight, sim: dict[str, Any]) -> None:
    s = flight.result.summary
    assert flight.result.completed and s["mission_completed"]
    assert s["alliance_count_sequence"] == sim["alliance_count_sequence"] == [1, 2, 1]

    def alliances(summary: dict[str, Any]) -> dict[str, tuple[list[int], int]]:
        return {a["objective"]: (sorted(a["members"]), a["leader"]) for a in summary["alliances"]}

    assert alliances(s) == alliances(sim)
    assert s["min_separation_m"] > copters().parameters.d_wing_m
    assert s["final_formation_error_m"] < 2.0


def test_trajectories_agree_with_simulate(flight: CopterFlight, tmp_path: Path) -> None:
    assert_agrees_with_simulate(
        copters(),
        flight.result.run_dir,
        tmp_path,
        event_time_tolerance_s=EVENT_TIME_TOLERANCE_S,
        median_deviation_m=MEDIAN_DEVIATION_M,
        max_deviation_m=MAX_DEVIATION_M,
    )


def test_every_vehicle_still_hovers_armed_40_s_after_the_mission(flight: CopterFlight) -> None:
    """The real requirement (issue 10): not "the mode is called hold" but airborne, armed, at
    the mission's altitude, in no landing or return mode, 40 s of vehicle time later."""
    st = flight.after_hold
    assert st.sim_time >= flight.done_at_s + HOLD_S
    altitude = copters().flight.altitude_m
    for i, sysid in enumerate(st.sysids):
        where = f"vehicle {sysid} ({st.modes[i]}) {st.sim_time - flight.done_at_s:.0f} s after"
        assert st.alive[i] and st.armed[i] and st.airborne[i], where
        assert abs(-st.positions[i, 2] - altitude) <= ALTITUDE_TOLERANCE_M, (
            where,
            -st.positions[i, 2],
        )
        assert not any(w in st.modes[i].upper() for w in ("LAND", "RTL", "RETURN")), where
        assert float(np.hypot(*st.velocities[i, :2])) < 1.0, where
