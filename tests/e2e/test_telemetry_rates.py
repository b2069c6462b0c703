"""The position rate the ground station requests, chosen from the control rate and the fleet
size so that the fleet's position frames stay within the receive budget (no network)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs_alliance.orchestrator.options import (
    POSITION_FRAMES_BUDGET,
    FlightOptions,
    position_rate_hz,
    telemetry_rates,
)
from tests.e2e.conftest import paper


@pytest.mark.parametrize(
    ("control_hz", "vehicles", "want"),
    [
        (10.0, 5, 20.0),  # twice the control rate
        (10.0, 500, 20.0),  # 10,000 frames/s: at the budget
        (10.0, 800, 12.5),  # the budget's share
        (10.0, 1000, 10.0),
        (10.0, 5000, 10.0),  # never below the control rate
        (40.0, 10, 50.0),  # at most 50 Hz
        (60.0, 10, 60.0),  # ... but never below the control rate
        (10.0, 0, 20.0),
    ],
)
def test_position_rate_from_fleet_size(control_hz: float, vehicles: int, want: float) -> None:
    rate = position_rate_hz(control_hz, vehicles)
    assert rate == pytest.approx(want)
    if rate > control_hz:
        assert rate * vehicles <= POSITION_FRAMES_BUDGET + 1e-9


def test_telemetry_requests_of_the_paper_mission(tmp_path: Path) -> None:
    mission = paper()
    assert (mission.control.rate_hz, len(mission.sysids)) == (10.0, 5)
    local = dict(telemetry_rates(mission, FlightOptions((), tmp_path, position_source="local")))
    glob = dict(telemetry_rates(mission, FlightOptions((), tmp_path, position_source="global")))
    assert (local["LOCAL_POSITION_NED"], local["GLOBAL_POSITION_INT"]) == (20.0, 1.0)
    assert (glob["LOCAL_POSITION_NED"], glob["GLOBAL_POSITION_INT"]) == (1.0, 20.0)
    assert local["ATTITUDE"] == 2.0 and local["SYS_STATUS"] == local["BATTERY_STATUS"] == 1.0
