"""Mode names per autopilot personality (docs/mavlink.md "Modes")."""

from __future__ import annotations

import pytest

from gcs_alliance.fleet.modes import (
    MAV_AUTOPILOT_ARDUPILOTMEGA as APM,
)
from gcs_alliance.fleet.modes import (
    MAV_AUTOPILOT_PX4 as PX4,
)
from gcs_alliance.fleet.modes import (
    autopilot_name,
    mode_name,
    mode_request,
    px4_custom_mode,
)

QUAD, PLANE = 2, 1


@pytest.mark.parametrize(
    ("number", "name"),
    [
        (0, "STABILIZE"),
        (2, "ALT_HOLD"),
        (3, "AUTO"),
        (4, "GUIDED"),
        (5, "LOITER"),
        (6, "RTL"),
        (9, "LAND"),
        (17, "BRAKE"),
    ],
)
def test_arducopter(number: int, name: str) -> None:
    assert mode_name(APM, QUAD, number) == name
    assert mode_request(APM, QUAD, name.lower()) == (number, 0)


def test_arduplane_for_fixed_wing() -> None:
    assert mode_name(APM, PLANE, 15) == "GUIDED"
    assert mode_request(APM, PLANE, "GUIDED") == (15, 0)
    assert mode_name(APM, QUAD, 99) == "MODE(99)"


@pytest.mark.parametrize(
    ("main", "sub", "name"),
    [
        (6, 0, "OFFBOARD"),
        (3, 0, "POSCTL"),
        (4, 2, "TAKEOFF"),
        (4, 3, "HOLD"),
        (4, 4, "MISSION"),
        (4, 5, "RTL"),
        (4, 6, "LAND"),
    ],
)
def test_px4(main: int, sub: int, name: str) -> None:
    assert mode_name(PX4, QUAD, px4_custom_mode(main, sub)) == name
    assert mode_request(PX4, QUAD, name) == (main, sub)


def test_px4_offboard_custom_mode_value() -> None:
    assert px4_custom_mode(6) == 0x00060000
    assert mode_name(PX4, QUAD, 0x00060000) == "OFFBOARD"
    assert mode_name(PX4, QUAD, 0x7F000000) == "MODE(0x7F000000)"


def test_unknown_names_and_autopilots() -> None:
    with pytest.raises(ValueError, match=r"unknown mode 'WARP'; known: .*GUIDED"):
        mode_request(APM, QUAD, "WARP")
    with pytest.raises(ValueError, match="OFFBOARD"):
        mode_request(PX4, QUAD, "GUIDED")
    with pytest.raises(ValueError, match="no known mode names"):
        mode_request(0, QUAD, "GUIDED")
    assert mode_name(0, QUAD, 4) == "MODE(4)"
    assert (autopilot_name(APM), autopilot_name(PX4), autopilot_name(0)) == (
        "ArduPilot",
        "PX4",
        "autopilot 0",
    )


def test_role_modes_exist_in_the_tables() -> None:
    from gcs_alliance.fleet.modes import NEEDS_PILOT, ROLE_MODES, role_mode

    assert role_mode(APM, "guided") == "GUIDED" and role_mode(PX4, "guided") == "OFFBOARD"
    assert role_mode(APM, "brake") == "BRAKE" and role_mode(PX4, "hold") == "HOLD"
    assert role_mode(APM, "hold") == "GUIDED"  # with a position-hold target, never LOITER
    assert not set(ROLE_MODES[APM].values()) & NEEDS_PILOT  # no role needs a pilot's sticks
    for autopilot, roles in ROLE_MODES.items():
        for name in roles.values():
            mode_request(autopilot, QUAD, name)  # each is a real, settable mode
    with pytest.raises(ValueError, match="no 'guided' mode known for autopilot 0"):
        role_mode(0, "guided")
