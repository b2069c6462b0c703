"""Acceptance of issue 4: the paper's mission flown through MAVLink on a 5-vehicle mock at 20x
meets the in-process simulation's numbers, for both autopilot personalities, and its
trajectories agree with `simulate` replayed from the same initial state."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from gcs_alliance.link.tlog import read_records
from gcs_alliance.record.run import read_run
from tests.e2e.conftest import assert_agrees_with_simulate, fly_on_swarm, paper

pytestmark = [pytest.mark.network, pytest.mark.slow]

# Tolerances of the trajectory comparison (docs/ground-station.md, "Agreement with simulate").
EVENT_TIME_TOLERANCE_S = 2.0
MEDIAN_DEVIATION_M = 15.0
MAX_DEVIATION_M = 200.0


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def flight(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp(request.param) / "run"
    result, _ = asyncio.run(fly_on_swarm(paper(), out, autopilot=request.param))
    return result


def test_mission_meets_the_papers_numbers(flight: Any) -> None:
    s = flight.summary
    assert flight.completed and s["mission_completed"]
    assert s["alliance_count_sequence"] == [1, 2, 1]
    by_objective = {a["objective"]: a for a in s["alliances"]}
    assert len(by_objective["A"]["members"]) == 3 and len(by_objective["B"]["members"]) == 2
    assert by_objective["A"]["leader"] == 4  # the middle member of the 3-member alliance
    assert s["min_separation_m"] > 6.0
    assert sorted(s["final_speeds_mps"]) == ["1", "2", "3", "4", "5"]
    for v in s["final_speeds_mps"].values():
        assert abs(v - 12.5) <= 0.3
    assert s["final_yaw_spread_deg"] < 2.0
    assert s["final_formation_error_m"] < 2.0
    # Ticks at whole control periods of vehicle time; a loop starved of CPU skips periods
    # (counted) rather than drifting, so the rate is at most 10 Hz and, here, near it.
    run = read_run(flight.run_dir)
    periods = np.diff(run.time) / 0.1
    np.testing.assert_allclose(periods, np.rint(periods), atol=1e-6)
    assert np.all(periods >= 1 - 1e-6)
    assert s["gcs"]["ticks"] + s["gcs"]["skipped_ticks"] == round(run.time[-1] / 0.1) + 1
    assert 5.0 <= s["gcs"]["control_rate_vehicle_hz"] <= 10.0 + 1e-6


def test_trajectories_agree_with_simulate(flight: Any, tmp_path: Path) -> None:
    assert_agrees_with_simulate(
        paper(),
        flight.run_dir,
        tmp_path,
        event_time_tolerance_s=EVENT_TIME_TOLERANCE_S,
        median_deviation_m=MEDIAN_DEVIATION_M,
        max_deviation_m=MAX_DEVIATION_M,
    )


def test_tlog_opens_and_counts_every_setpoint(flight: Any) -> None:
    tlog = flight.run_dir / "flight.tlog"
    conn = mavutil.mavlink_connection(str(tlog))
    setpoints = 0
    heartbeats_from_vehicles = 0
    while (m := conn.recv_match(blocking=False)) is not None:
        if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            setpoints += 1
        elif m.get_type() == "HEARTBEAT" and m.get_srcSystem() in range(1, 6):
            heartbeats_from_vehicles += 1
    conn.close()
    assert setpoints == flight.summary["gcs"]["setpoints_sent"] > 1000
    assert heartbeats_from_vehicles > 100
    # Every record is stamped with wall time within the flight (microseconds since the epoch).
    stamps = np.array([t for t, _ in read_records(tlog)], dtype=float) * 1e-6
    assert stamps.max() - stamps.min() < flight.summary["gcs"]["wall_time_s"] + 60.0


def test_each_vehicle_gets_about_one_setpoint_per_period(flight: Any) -> None:
    """Setpoints go out as each vehicle's sample arrives (FlightOptions.send_on_arrival), not
    all at the tick: still about one per vehicle per control period (a sample is served when
    it is at least 0.75 period after the one the last setpoint used, so with position at
    20 Hz some periods are served 120 ms apart: the demo measured 0.88 per vehicle per tick)."""
    g = flight.summary["gcs"]
    per_period = g["setpoints_offered"] / (g["ticks"] * 5)
    assert 0.8 <= per_period <= 1.2, per_period
    assert g["skipped_ticks"] == 0


def test_run_directory_is_complete(flight: Any) -> None:
    d = flight.run_dir
    for name in ("meta.json", "states.f64", "events.jsonl", "summary.json", "flight.tlog"):
        assert (d / name).stat().st_size > 0, name
    summary = json.loads((d / "summary.json").read_text())
    assert summary["source"] == "gcs"
    assert summary["gcs"]["latency_p99_ms"] is not None
