"""The position rate the ground station requests, chosen from the control rate and the fleet
size so that the fleet's position frames stay within the receive budget (no network)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs_alliance.orchestrator.options import (
    POSITION_FRAMES_BUDGET,
    FlightOptions,
    expected_on_link,
    position_rate_hz,
    serial_link_plan,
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


def test_serial_links_get_planned_rates_for_the_vehicles_they_may_carry(tmp_path: Path) -> None:
    mission = paper()
    options = FlightOptions((), tmp_path, position_source="global")
    radios = ("/dev/ttyUSB0,57600", "/dev/ttyUSB1,57600")
    # no fleet[].url: any link may carry the whole fleet until the vehicles are seen
    assert expected_on_link(mission, radios[0], radios) == 5
    plan = serial_link_plan(mission, options, 57600, 5)
    assert (plan.position, plan.position_hz, plan.setpoint_hz) == ("GLOBAL_POSITION_INT", 6.1, 6.1)
    assert serial_link_plan(mission, options, 57600, 1).position_hz == 20.0
    # fleet[].url names the radio of each vehicle: 3 on one, 2 on the other
    fleet = tuple(
        v.model_copy(update={"url": radios[0] if v.sysid <= 3 else radios[1]})
        for v in mission.fleet
    )
    named = mission.model_copy(update={"fleet": fleet})
    assert [expected_on_link(named, u, radios) for u in radios] == [3, 2]
    # a command-line URL beside named ones: the vehicles not named on another link
    assert expected_on_link(named, "/dev/ttyUSB2,57600", (*radios, "/dev/ttyUSB2,57600")) == 1
