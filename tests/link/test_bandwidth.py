"""The rates a slow serial link gets (a pure function, no link): frame sizes from the dialect,
the fast-link rates kept when they fit, lowered in order when they do not, never over the
budget, refused below 1 Hz."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.errors import EXIT_BAD_INPUT, LinkError
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.bandwidth import (
    LINK_SHARE,
    MIN_POSITION_HZ,
    SLOW_STREAM_HZ,
    UNUSED_STREAMS,
    frame_bytes,
    line_bytes_per_s,
    plan_link,
)
from gcs_alliance.link.codec import Encoder
from gcs_alliance.orchestrator.options import telemetry_requests

LPN = "LOCAL_POSITION_NED"


def wanted(vehicles: int = 3, control_hz: float = 10.0) -> tuple[tuple[str, float], ...]:
    return telemetry_requests(control_hz, vehicles, "local")


def test_frame_sizes_are_the_encoded_frames() -> None:
    assert line_bytes_per_s(57600) == 5760.0
    assert frame_bytes("HEARTBEAT") == 21
    assert frame_bytes(LPN) == frame_bytes("GLOBAL_POSITION_INT") == 40
    assert frame_bytes("SET_POSITION_TARGET_LOCAL_NED") == 65
    # what goes on the wire: a moving vehicle's position (no trailing zeros to cut) and our
    # setpoint, encoded as the link encodes them
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    lpn = mavlink.MAVLink_local_position_ned_message(1000, 1.0, 2.0, -20.0, 3.0, 4.0, -0.5)
    assert len(lpn.pack(mav)) == frame_bytes(LPN)
    sp = msgs.set_position_target_local_ned(
        1, time_boot_ms=1000, velocity=(1.0, 2.0, -0.5), acceleration=(0.1, 0.2, 0.0)
    )
    assert len(Encoder(255, 190).encode(sp)) == frame_bytes("SET_POSITION_TARGET_LOCAL_NED")
    with pytest.raises(ValueError, match="unknown MAVLink message"):
        frame_bytes("NOPE")


def test_one_vehicle_on_a_57600_radio_keeps_the_fast_link_rates() -> None:
    plan = plan_link(57600, 1, 10.0, wanted(1), LPN)
    assert not plan.reduced
    rates = dict(plan.telemetry)
    assert (plan.position_hz, plan.setpoint_hz) == (20.0, 10.0)
    assert rates[LPN] == 20.0 and rates["ATTITUDE"] == 2.0 and rates["SYS_STATUS"] == 1.0
    assert rates["GPS_RAW_INT"] == SLOW_STREAM_HZ  # the fix check before arming, slowly
    assert all(rates[name] == 0.0 for name in UNUSED_STREAMS)  # turned off
    # 20 x 40 B positions + 10 x 65 B setpoints + the slow streams and heartbeats
    assert plan.bytes_s == pytest.approx(1765.4, abs=1.0)


def test_three_vehicles_lower_the_slow_streams_then_the_positions() -> None:
    plan = plan_link(57600, 3, 10.0, wanted(3), LPN)
    assert plan.reduced and plan.budget_bytes_s == pytest.approx(5760 * LINK_SHARE)
    rates = dict(plan.telemetry)
    assert rates["ATTITUDE"] == rates["SYS_STATUS"] == rates["BATTERY_STATUS"] == SLOW_STREAM_HZ
    assert rates["GLOBAL_POSITION_INT"] == SLOW_STREAM_HZ
    assert plan.position_hz == 13.3 and plan.setpoint_hz == 10.0  # still a setpoint a period
    assert plan.bytes_s <= plan.budget_bytes_s
    assert plan.down_bytes_s == pytest.approx(2055.5, abs=1.0)
    assert plan.up_bytes_s == pytest.approx(1971.0, abs=1.0)
    text = plan.describe()
    for part in ("57600 baud", "5760 B/s", "70%", "4032 B/s", "3 vehicle(s)", f"{LPN} 13.3 Hz"):
        assert part in text
    assert "setpoints at 10 Hz per vehicle" in text and "off: VFR_HUD" in text
    assert "ATTITUDE, SYS_STATUS, BATTERY_STATUS, GPS_RAW_INT 0.5 Hz" in text


@pytest.mark.parametrize(
    ("baud", "vehicles", "position_hz"),
    [(57600, 5, 6.1), (57600, 10, 2.3), (115200, 5, 20.0), (115200, 10, 6.1)],
)
def test_below_the_control_rate_one_setpoint_per_sample(
    baud: int, vehicles: int, position_hz: float
) -> None:
    plan = plan_link(baud, vehicles, 10.0, wanted(vehicles), LPN)
    assert plan.position_hz == position_hz
    assert plan.setpoint_hz == min(position_hz, 10.0)
    assert plan.bytes_s <= plan.budget_bytes_s


def test_too_many_vehicles_for_the_baud_is_refused_with_what_it_would_need() -> None:
    with pytest.raises(LinkError) as info:
        plan_link(57600, 20, 10.0, wanted(20), LPN)
    text = str(info.value)
    assert "57600 baud link cannot carry 20 vehicle(s)" in text and "fewer vehicles" in text
    assert info.value.exit_code == EXIT_BAD_INPUT


def test_the_position_message_must_be_wanted() -> None:
    with pytest.raises(ValueError, match="GLOBAL_POSITION_INT is not among"):
        plan_link(57600, 1, 10.0, (("LOCAL_POSITION_NED", 20.0),), "GLOBAL_POSITION_INT")


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    baud=st.sampled_from([9600, 19200, 38400, 57600, 115200, 230400, 921600]),
    vehicles=st.integers(1, 60),
    control_hz=st.sampled_from([2.0, 5.0, 10.0, 20.0, 50.0]),
)
def test_every_plan_fits_its_budget(baud: int, vehicles: int, control_hz: float) -> None:
    fast = telemetry_requests(control_hz, vehicles, "global")
    try:
        plan = plan_link(baud, vehicles, control_hz, fast, "GLOBAL_POSITION_INT")
    except LinkError:
        # refused only when 1 Hz does not fit
        return
    assert plan.bytes_s <= plan.budget_bytes_s + 1e-6
    assert MIN_POSITION_HZ <= plan.position_hz <= dict(fast)["GLOBAL_POSITION_INT"]
    assert plan.setpoint_hz == min(plan.position_hz, control_hz)
    # lowered only when needed: the fast-link rates whenever they fit
    unlimited = plan_link(20_000_000, vehicles, control_hz, fast, "GLOBAL_POSITION_INT")
    assert not unlimited.reduced
    assert plan.reduced == (unlimited.bytes_s > plan.budget_bytes_s)
    if not plan.reduced:
        assert plan.telemetry == unlimited.telemetry


def test_a_big_fleet_gets_lean_telemetry() -> None:
    # issue 13: above 250 vehicles only what the control loop reads, the rest off (0 Hz)
    assert dict(telemetry_requests(10.0, 250, "local"))["ATTITUDE"] == 2.0
    lean = dict(telemetry_requests(10.0, 1000, "local"))
    assert lean["LOCAL_POSITION_NED"] == 10.0 and lean["SYS_STATUS"] == 1.0
    off = [name for name, hz in lean.items() if hz == 0.0]
    assert set(off) == {"GLOBAL_POSITION_INT", "ATTITUDE", "BATTERY_STATUS", *UNUSED_STREAMS}
    assert dict(telemetry_requests(10.0, 1000, "global"))["GLOBAL_POSITION_INT"] == 10.0
