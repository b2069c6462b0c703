"""Fixed-wing guidance (core/fixedwing.py, docs/algorithm.md section 12): numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gcs_alliance.core.fixedwing import (
    BAND_RETURN_MPS2,
    COMMAND_LEAD_S,
    GRAVITY,
    LATERAL_FLOOR_MPS2,
    SPEED_RATE_FLOOR_MPS2,
    FixedWingLimits,
    angle_diff_deg,
    course_deg,
    due,
    fixed_wing_command,
    lead_state,
)

PAPER = FixedWingLimits(v_min_mps=40 / 3.6, v_max_mps=60 / 3.6, max_bank_deg=30.0)


def test_turn_radius_is_v_squared_over_g_tan_bank() -> None:
    # 60 km/h at 30 degrees: 16.667^2 / (9.80665 * 0.57735) = 49.06 m
    assert_allclose(PAPER.min_turn_radius_m(60 / 3.6), 49.06, atol=0.01)
    # 40 km/h: 21.80 m; 45 degrees at 22 m/s (ArduPlane's cruise): 49.35 m
    assert_allclose(PAPER.min_turn_radius_m(40 / 3.6), 21.80, atol=0.01)
    plane = FixedWingLimits(10.0, 30.0, max_bank_deg=45.0)
    assert_allclose(plane.min_turn_radius_m(22.0), 22.0**2 / GRAVITY, rtol=1e-12)
    assert_allclose(PAPER.max_lateral_mps2, GRAVITY * math.tan(math.radians(30)), rtol=1e-12)


def test_speed_band_is_respected() -> None:
    n = 4
    vel = np.array([[0.0, 5.0], [30.0, 0.0], [12.5, 0.0], [0.0, -14.0]])
    c = fixed_wing_command(np.zeros((n, 2)), vel, np.zeros((n, 2)), np.full(n, 100.0), PAPER)
    assert_allclose(c.airspeed_mps, [40 / 3.6, 60 / 3.6, 12.5, 14.0])
    assert_allclose(c.course_deg, [90.0, 0.0, 0.0, 270.0])
    assert_allclose(c.altitude_m, 100.0)
    # no acceleration asked: the floors (0.05 m/s^2, ArduPlane's own for CHANGE_HEADING); the
    # two outside the band are brought in at 1 m/s^2 (simulate's clamp: at once)
    assert_allclose(c.lateral_mps2, LATERAL_FLOOR_MPS2)
    assert_allclose(c.speed_rate_mps2, [BAND_RETURN_MPS2, BAND_RETURN_MPS2, 0.05, 0.05])
    assert BAND_RETURN_MPS2 == 1.0
    assert LATERAL_FLOOR_MPS2 == SPEED_RATE_FLOOR_MPS2 == 0.05


def test_law_acceleration_is_carried_over_the_lookahead() -> None:
    # 12.5 m/s north, u = (0.3, 0.8) m/s^2 over T = 10 s: 0.3 along, 0.8 across (east, to the
    # right); airspeed 12.5 + 3 = 15.5 m/s, course atan(8 / 15.5) = 27.30 degrees; turn at 0.8
    c = fixed_wing_command(
        np.zeros((1, 2)), np.array([[12.5, 0.0]]), np.array([[0.3, 0.8]]), np.zeros(1), PAPER
    )
    assert_allclose(c.course_deg, [math.degrees(math.atan2(8.0, 15.5))])
    assert c.course_deg[0] == pytest.approx(27.30, abs=0.01)
    assert_allclose(c.airspeed_mps, [15.5])
    assert_allclose(c.lateral_mps2, [0.8])
    assert_allclose(c.speed_rate_mps2, [0.3])
    # slowing down: u = -0.5 along -> 12.5 - 5 = 7.5 m/s -> v_min, at 0.5 m/s^2
    c = fixed_wing_command(
        np.zeros((1, 2)), np.array([[0.0, 12.5]]), np.array([[0.0, -0.5]]), np.zeros(1), PAPER
    )
    assert_allclose(c.airspeed_mps, [40 / 3.6])
    assert_allclose(c.speed_rate_mps2, [0.5])
    assert_allclose(c.course_deg, [90.0])


def test_a_turn_asks_no_speed_and_braking_at_the_floor_never_reverses_the_course() -> None:
    # as simulate's point mass: a turn at the law's full u (1.5 m/s^2 across) keeps the speed
    # (|v + u T| would be 19.5 m/s, past v_max); a braking demand below the floor (12.5 - 15 m/s
    # along) is dropped, the course leads by atan(c T / v_min) = atan(1 / 11.11) = 5.14 degrees
    # to the side the law turns, not by the 158 degrees of v + u T
    vel = np.array([[12.5, 0.0], [12.5, 0.0], [12.5, 0.0]])
    u = np.array([[0.0, 1.5], [-1.5, 0.1], [-1.5, -0.1]])
    c = fixed_wing_command(np.zeros((3, 2)), vel, u, np.zeros(3), PAPER)
    assert_allclose(c.airspeed_mps, [12.5, 40 / 3.6, 40 / 3.6])
    lead = math.degrees(math.atan2(1.0, 40 / 3.6))
    assert lead == pytest.approx(5.14, abs=0.01)
    assert_allclose(c.course_deg, [math.degrees(math.atan2(15.0, 12.5)), lead, 360.0 - lead])
    assert_allclose(c.lateral_mps2, [1.5, 0.1, 0.1])  # the law's own |c|, no floor above it
    assert_allclose(c.speed_rate_mps2, [0.05, 1.5, 1.5])


def test_course_turn_and_rate_are_bounded_by_the_bank_limit() -> None:
    # 2 s look-ahead, u = 10 m/s^2 across at 12.5 m/s: the lead atan(20 / 12.5) = 58 degrees is
    # past the reachable turn a_max / V * T = 5.662 / 12.5 * 2 rad = 51.90 degrees
    lim = FixedWingLimits(40 / 3.6, 60 / 3.6, max_bank_deg=30.0, lookahead_s=2.0)
    vel = np.array([[12.5, 0.0], [12.5, 0.0], [0.0, 12.5]])
    u = np.array([[0.0, 10.0], [0.0, -10.0], [-10.0, 0.0]])
    c = fixed_wing_command(np.zeros((3, 2)), vel, u, np.zeros(3), lim)
    reach = math.degrees(lim.max_lateral_mps2 / 12.5 * 2.0)
    assert reach == pytest.approx(51.90, abs=0.01)
    assert_allclose(c.course_deg, [reach, 360.0 - reach, 90.0 + reach], atol=1e-9)
    assert_allclose(c.airspeed_mps, 12.5)  # a turn asks for no speed
    assert_allclose(c.lateral_mps2, lim.max_lateral_mps2)  # never past 30 degrees of bank
    # the target is 2 R = 55.2 m out (more than V T = 25 m)
    assert_allclose(np.hypot(*c.target_m.T), 2 * lim.min_turn_radius_m(12.5), rtol=1e-12)
    assert 2 * lim.min_turn_radius_m(12.5) == pytest.approx(55.19, abs=0.01)


def test_target_is_ahead_on_the_course() -> None:
    pos = np.array([[100.0, -50.0]])
    vel = np.array([[10.0, 10.0]])  # 14.14 m/s at 45 degrees
    c = fixed_wing_command(pos, vel, np.zeros((1, 2)), np.array([80.0]), PAPER)
    d = math.hypot(10, 10) * PAPER.lookahead_s  # 141.4 m: more than 2 R = 2 * 35.3 m
    assert_allclose(c.target_m, pos + d / math.sqrt(2), rtol=1e-12)
    assert_allclose(c.course_deg, [45.0])


def test_still_vehicle_takes_the_law_s_direction_and_no_command_keeps_its_own() -> None:
    vel = np.array([[0.0, 0.0], [0.0, -12.0]])
    u = np.array([[-0.5, 0.0], [0.0, 0.0]])
    c = fixed_wing_command(np.zeros((2, 2)), vel, u, np.zeros(2), PAPER)
    assert_allclose(c.course_deg, [180.0, 270.0])
    assert_allclose(c.airspeed_mps, [40 / 3.6, 12.0])


def test_lead_state_flies_the_law_over_the_command_lead() -> None:
    # 12.5 m/s north turning east at 1 m/s^2, 0.5 s on: (6.25, 0.125) m, (12.5, 0.5) m/s
    assert COMMAND_LEAD_S == 0.5
    pos, vel = lead_state([[10.0, -3.0]], [[12.5, 0.0]], [[0.0, 1.0]], COMMAND_LEAD_S)
    assert_allclose(pos, [[16.25, -2.875]])
    assert_allclose(vel, [[12.5, 0.5]])
    pos, vel = lead_state([[10.0, -3.0]], [[12.5, 0.0]], [[0.0, 1.0]], 0.0)
    assert_allclose(pos, [[10.0, -3.0]])
    assert_allclose(vel, [[12.5, 0.0]])


def test_bad_limits_are_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match="speed band"):
        FixedWingLimits(20.0, 10.0)
    with pytest.raises(ValueError, match="max_bank_deg"):
        FixedWingLimits(10.0, 20.0, max_bank_deg=90.0)
    with pytest.raises(ValueError, match="lookahead_s"):
        FixedWingLimits(10.0, 20.0, lookahead_s=0.0)


def test_angles_wrap() -> None:
    assert_allclose(angle_diff_deg([359.0, 1.0, 180.0], [1.0, 359.0, 0.0]), [-2.0, 2.0, -180.0])
    assert_allclose(course_deg(np.array([[-1.0, -1e-12]])), [180.0], atol=1e-9)


def test_due_deadband_gap_and_refresh() -> None:
    last_t = np.array([-np.inf, 0.0, 0.0, 0.0, 9.8])
    last_v = np.array([np.nan, 10.0, 10.0, 358.0, 10.0])
    value = np.array([10.0, 10.5, 13.5, 3.0, 30.0])
    # t = 1: never sent -> due; moved 0.5 < 2 -> not; 3.5 > 2 -> due; 358 -> 3 is 5 -> due;
    # moved 20 but 0.2 s after the last -> not (min gap 0.5 s)
    got = due(1.0, last_t, last_v, value, deadband=2.0, min_gap_s=0.5, refresh_s=5.0, angular=True)
    assert got.tolist() == [True, False, True, True, False]
    # t = 5: the unchanged one is refreshed
    got = due(5.0, last_t, last_v, value, deadband=2.0, min_gap_s=0.5, refresh_s=5.0)
    assert got[1]


@settings(derandomize=True, max_examples=200, deadline=None)  # a loaded machine
@given(
    st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50),
    st.floats(5.0, 80.0), st.floats(0.5, 30.0),
)  # fmt: skip
def test_outputs_always_within_envelope(
    vn: float, ve: float, cn: float, ce: float, bank: float, lookahead: float
) -> None:
    lim = FixedWingLimits(10.0, 25.0, max_bank_deg=bank, lookahead_s=lookahead)
    c = fixed_wing_command(
        np.zeros((1, 2)), np.array([[vn, ve]]), np.array([[cn, ce]]) / 10, np.zeros(1), lim
    )
    assert 10.0 <= c.airspeed_mps[0] <= 25.0
    assert 0.0 <= c.course_deg[0] < 360.0
    assert LATERAL_FLOOR_MPS2 <= c.lateral_mps2[0] <= lim.max_lateral_mps2 + 1e-12
    reach = math.degrees(lim.max_lateral_mps2 / c.airspeed_mps[0] * lookahead)
    if math.hypot(vn, ve) > 1e-3:
        own = math.degrees(math.atan2(ve, vn)) % 360.0
        assert abs(angle_diff_deg(c.course_deg, own)[0]) <= min(reach, 180.0) + 1e-9
    dist = math.hypot(*c.target_m[0])
    assert dist >= 2 * lim.min_turn_radius_m(c.airspeed_mps[0]) - 1e-9


def test_px4_course_leads_for_its_own_course_loop() -> None:
    # PX4 steers at p_gain sin(error), p_gain = 4 pi 0.7 / 10 = 0.8796 1/s: to turn at the
    # law's c / V the bearing leads by asin(c / (0.8796 V)): 2.585 degrees for c = 0.5 m/s^2 at
    # 12.605 m/s (V + a 0.35 s: the airspeed leads by 0.35 s only), not ArduPlane's
    # atan(c T / V) = 21.6
    from gcs_alliance.core.fixedwing import PX4_COURSE_GAIN, PX4_SPEED_HORIZON_S

    assert_allclose(PX4_COURSE_GAIN, 0.87965, atol=1e-5)
    vel = np.array([[12.5, 0.0], [12.5, 0.0], [12.5, 0.0]])
    u = np.array([[0.3, 0.5], [0.0, -20.0], [0.0, 0.0]])
    c = fixed_wing_command(
        np.zeros((3, 2)), vel, u, np.zeros(3), PAPER,
        course_gain=PX4_COURSE_GAIN, speed_horizon_s=PX4_SPEED_HORIZON_S,
    )  # fmt: skip
    assert_allclose(c.course_deg[0], math.degrees(math.asin(0.5 / (PX4_COURSE_GAIN * 12.605))))
    assert_allclose(c.course_deg[0], 2.5846, atol=1e-4)
    assert_allclose(c.airspeed_mps, [12.5 + 0.3 * 0.35, 12.5, 12.5])
    # the hardest turn: the bank limit's a_max = 5.66 m/s^2 -> asin(5.66 / 11.0) = 30.99 deg left
    assert_allclose(c.course_deg[1], 360.0 - 30.9923, atol=1e-4)
    assert c.course_deg[2] == 0.0
    # the target is on that course, max(V T, 2 R) ahead: 126.05 m for the first
    assert_allclose(np.hypot(*c.target_m[0]), 126.05, atol=1e-9)
    rad = math.radians(c.course_deg[0])
    assert_allclose(c.target_m[0], 126.05 * np.array([math.cos(rad), math.sin(rad)]), atol=1e-9)
    # flown by a course loop of that gain (error in rad -> turn rate), it turns at c / V
    rate = PX4_COURSE_GAIN * math.sin(rad)
    assert_allclose(rate * c.airspeed_mps[0], 0.5, rtol=1e-12)
