"""The fixed-wing point mass (gcs_alliance/core/plane_dynamics.py): it stays in its airspeed
band, turns no tighter than its bank allows, reaches a commanded course at the rate the turn
limit gives, converges on a loiter circle and climbs within its limits."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_alliance.core.plane_dynamics import (
    G,
    PlaneCommand,
    lateral_accel_limit,
    loiter_course,
    min_turn_radius,
    step_plane,
    wrap_angle,
)

DT = 0.05


def command(k: int, **kw: float) -> PlaneCommand:
    base = dict(course=0.0, rate_ff=0.0, lat_accel=5.0, airspeed=20.0, airspeed_rate=1.0,
                down=-100.0, climb_max=5.0, sink_max=5.0, k_alt=0.2)  # fmt: skip
    base.update(kw)
    return PlaneCommand(**{name: np.full(k, value) for name, value in base.items()})


Flight = tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray]


def fly(cmd: PlaneCommand, seconds: float, speed: float = 20.0, course: float = 0.0,
        z: float = -100.0) -> Flight:  # fmt: skip
    pos = np.array([[0.0, 0.0, z]])
    c, v, vz = np.array([course]), np.array([speed]), np.zeros(1)
    track = []
    for _ in range(round(seconds / DT)):
        pos, c, v, vz = step_plane(pos, c, v, vz, cmd, np.array([10.0]), np.array([30.0]), DT)
        track.append(pos[0].copy())
    return track, c, v, vz


def test_bank_limit_gives_the_minimum_turn_radius() -> None:
    assert math.isclose(float(lateral_accel_limit(np.array([45.0]))[0]), G, rel_tol=1e-9)
    r = float(min_turn_radius(np.array([22.0]), np.array([30.0]))[0])
    assert math.isclose(r, 22.0**2 / (G * math.tan(math.radians(30.0))), rel_tol=1e-9)
    # a turn held at the limit (a large feed-forward) flies a circle of that radius
    lat = float(lateral_accel_limit(np.array([30.0]))[0])
    track, *_ = fly(command(1, rate_ff=10.0, lat_accel=lat, airspeed=22.0), 60.0, speed=22.0)
    east = np.array([p[1] for p in track])
    assert abs(float(np.ptp(east)) - 2 * r) < 0.01 * 2 * r, (np.ptp(east), r)


def test_course_command_is_reached_at_the_turn_rate() -> None:
    lat = 5.0
    _, c, _, _ = fly(command(1, course=math.radians(90), lat_accel=lat), 4.0)
    rate = lat / 20.0  # rad/s at 20 m/s
    assert abs(float(c[0]) - rate * 4.0) < 0.05  # still turning at the limit after 4 s
    _, c, _, _ = fly(command(1, course=math.radians(90), lat_accel=lat), 15.0)
    assert abs(float(wrap_angle(c - math.radians(90))[0])) < math.radians(0.5)


def test_airspeed_band_and_rate() -> None:
    _, _, v, _ = fly(command(1, airspeed=50.0, airspeed_rate=0.7), 5.0)
    assert abs(float(v[0]) - (20.0 + 0.7 * 5.0)) < 0.05
    _, _, v, _ = fly(command(1, airspeed=50.0, airspeed_rate=0.7), 60.0)
    assert float(v[0]) == 30.0  # v_max
    _, _, v, _ = fly(command(1, airspeed=0.0, airspeed_rate=2.0), 60.0)
    assert float(v[0]) == 10.0  # v_min: it never stops


def test_climb_is_limited_and_converges() -> None:
    track, *_ = fly(command(1, down=-200.0, climb_max=5.0), 10.0)
    climb = -np.diff([p[2] for p in track]) / DT
    assert climb.max() <= 5.0 + 1e-9
    track, _, _, _ = fly(command(1, down=-120.0, climb_max=5.0), 60.0)
    assert abs(track[-1][2] + 120.0) < 0.1


def test_loiter_course_converges_on_the_circle() -> None:
    pos = np.array([[300.0, -200.0, -100.0]])
    c, v, vz = np.array([0.0]), np.array([22.0]), np.zeros(1)
    centre, radius = np.array([[0.0, 0.0]]), np.array([80.0])
    ccw = np.array([False])
    dists = []
    for k in range(round(300.0 / DT)):
        want, ff = loiter_course(pos[:, :2], centre, radius, v, ccw)
        cmd = command(1, lat_accel=float(lateral_accel_limit(np.array([45.0]))[0]), airspeed=22.0)
        cmd = PlaneCommand(want, ff, cmd.lat_accel, cmd.airspeed, cmd.airspeed_rate, cmd.down,
                           cmd.climb_max, cmd.sink_max, cmd.k_alt)  # fmt: skip
        pos, c, v, vz = step_plane(pos, c, v, vz, cmd, np.array([10.0]), np.array([30.0]), DT)
        if k * DT > 200.0:
            dists.append(float(np.hypot(*pos[0, :2])))
    assert abs(np.mean(dists) - 80.0) < 5.0 and np.ptp(dists) < 10.0, (
        np.mean(dists),
        np.ptp(dists),
    )


@settings(derandomize=True, max_examples=30, deadline=None)
@given(
    course=st.floats(-math.pi, math.pi),
    cmd_course=st.floats(-math.pi, math.pi),
    speed=st.floats(10.0, 30.0),
    lat=st.floats(0.5, 20.0),
)
def test_turn_rate_never_exceeds_the_lateral_limit(
    course: float, cmd_course: float, speed: float, lat: float
) -> None:
    pos = np.zeros((1, 3))
    cmd = command(1, course=cmd_course, lat_accel=lat, airspeed=speed, rate_ff=1.0)
    _, c, v, _ = step_plane(pos, np.array([course]), np.array([speed]), np.zeros(1), cmd,
                            np.array([10.0]), np.array([30.0]), DT)  # fmt: skip
    turned = abs(float(wrap_angle(c - course)[0]))
    assert turned <= lat / max(float(v[0]), 1.0) * DT + 1e-9
    assert 10.0 <= float(v[0]) <= 30.0


def test_course_gain_is_per_vehicle() -> None:
    """``k_course``: PX4's NPFG gain (0.88 1/s) instead of K_COURSE (1.2): a 10 degree course
    error turns at 0.88 x 0.1745 = 0.1536 rad/s, not 0.2094, well inside the bank limit."""
    from gcs_alliance.core.plane_dynamics import K_COURSE, PX4_COURSE_GAIN

    err = math.radians(10.0)
    px4 = command(1, course=err)
    px4 = PlaneCommand(**{**px4.__dict__, "k_course": np.array([PX4_COURSE_GAIN])})
    pos = np.array([[0.0, 0.0, -100.0]])
    for cmd, gain in ((command(1, course=err), K_COURSE), (px4, PX4_COURSE_GAIN)):
        _, c, _, _ = step_plane(
            pos, np.zeros(1), np.array([20.0]), np.zeros(1), cmd, np.array([10.0]),
            np.array([30.0]), DT,
        )  # fmt: skip
        assert math.isclose(float(c[0]), gain * err * DT, rel_tol=1e-12)
    assert math.isclose(PX4_COURSE_GAIN, 4 * math.pi * 0.7 / 10, rel_tol=1e-15)
