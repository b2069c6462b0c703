"""No-fly zones in the core (docs/obstacles.md): the compiled obstacle pass equals its numpy
statement, the planner's legs keep their clearance, and the turning-circle guard keeps a
vehicle out of a zone whatever the law asks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from gcs_alliance.core.control import (
    ControlGains,
    Guidance,
    accelerations,
    accelerations_reference,
    obstacle_terms_reference,
)
from gcs_alliance.core.dynamics import step_point_mass
from gcs_alliance.core.obstacles import (
    clearance,
    obstacle_field,
    plan_path,
    segment_clearance,
    signed_distance,
)

U = [(2000, -600), (2000, 600), (1000, 600), (1000, 450), (1850, 450), (1850, -450),
     (1000, -450), (1000, -600)]  # fmt: skip
FIELD = obstacle_field(
    circles=[(1500.0, 1500.0, 100.0, 20.0), (-500.0, 800.0, 50.0, 0.0)],
    polygons=[(U, 30.0), ([(0, 0), (300, 50), (100, 400)], 10.0)],
)
GAINS = ControlGains()


def _fleet(seed: int, n: int) -> tuple[np.ndarray, np.ndarray, Guidance, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-1000.0, 2500.0, (n, 2))
    vel = rng.uniform(-17.0, 17.0, (n, 2))
    if seed % 5 == 0:
        vel[:5] = 0.0
    alliance = rng.integers(-1, 3, n).astype(np.intp)
    leader = np.full(n, -1, dtype=np.intp)
    for a in range(3):
        members = np.flatnonzero(alliance == a)
        if members.size:
            leader[members] = members[0]
    g = Guidance(
        alliance,
        leader,
        rng.uniform(-300.0, 300.0, (n, 2)),
        rng.uniform(-15.0, 15.0, (n, 2)),
        np.full(n, 100.0),
    )
    v_min = np.where(rng.random(n) < 0.5, 11.111, 0.0)
    return pos, vel, g, v_min


@pytest.mark.parametrize("seed", range(60))
def test_kernel_equals_reference(seed: int) -> None:
    pos, vel, g, v_min = _fleet(seed, 40)
    a = accelerations(pos, vel, g, GAINS, v_min=v_min, obstacles=FIELD)
    b = accelerations_reference(pos, vel, g, GAINS, v_min=v_min, obstacles=FIELD)
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    assert np.all(np.hypot(*a.T) <= GAINS.u_max * (1 + 1e-9))


def test_the_cases_exercise_both_terms() -> None:
    repelled = guarded = 0
    for seed in range(60):
        pos, vel, g, v_min = _fleet(seed, 40)
        base = accelerations_reference(pos, vel, g, GAINS, v_min=v_min)
        out, hit = obstacle_terms_reference(pos, vel, base, g.alliance >= 0, v_min, FIELD, GAINS)
        repelled += int(np.sum(np.any(np.abs(out - base) > 1e-12, axis=1) & ~hit))
        guarded += int(hit.sum())
    assert repelled > 50 and guarded > 50


def test_without_obstacles_the_law_is_bit_equal() -> None:
    pos, vel, g, v_min = _fleet(3, 40)
    none = obstacle_field()
    a = accelerations(pos, vel, g, GAINS, v_min=v_min)
    assert np.array_equal(a, accelerations(pos, vel, g, GAINS, v_min=v_min, obstacles=none))
    assert np.array_equal(a, accelerations(pos, vel, g, GAINS, v_min=v_min, obstacles=None))


def test_signed_distance_of_a_circle_and_a_polygon() -> None:
    sd, normal = signed_distance([(1500.0, 0.0), (1500.0, 500.0)], FIELD)
    assert sd[0, 2] == pytest.approx(350.0 - 30.0)  # in the U's pocket, 350 m from its bottom
    assert sd[1, 2] == pytest.approx(-50.0 - 30.0)  # inside the U's arm
    np.testing.assert_allclose(normal[0, 2], (-1.0, 0.0))
    assert sd[0, 0] == pytest.approx(1500.0 - 120.0)


@pytest.mark.parametrize("clear", [10.0, 80.0, 150.0])
def test_planned_legs_keep_their_clearance(clear: float) -> None:
    path = plan_path((0.0, -1000.0), (3500.0, 0.0), FIELD, clear)
    assert path is not None and path[-1] == (3500.0, 0.0)
    pts = np.array([(0.0, -1000.0), *path])
    legs = segment_clearance(pts[:-1], pts[1:], FIELD)
    assert np.all(legs[1:-1] >= clear - 1e-6) and np.all(legs >= 0.0)
    # Out of the U's pocket: the straight line is blocked, the path is not.
    path = plan_path((1500.0, 0.0), (3500.0, 0.0), FIELD, clear)
    assert path is not None and len(path) >= 3


def test_no_path_is_none() -> None:
    closed = obstacle_field(polygons=[([(-10, -10), (10, -10), (10, 10), (-10, 10)], 5.0)])
    box = [(-500, -500), (500, -500), (500, 500), (-500, 500), (-500, 400), (400, 400),
           (400, -400), (-400, -400), (-400, 400), (-500, 400)]  # fmt: skip
    assert plan_path((0.0, 100.0), (2000.0, 0.0), closed, 50.0) is not None
    ring = obstacle_field(
        polygons=[(box[:4], 0.0)], circles=[(0.0, 0.0, 10.0, 0.0)]
    )  # the goal inside a solid square: unreachable
    assert plan_path((2000.0, 0.0), (0.0, 300.0), ring, 10.0) is None


@settings(
    max_examples=40,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.filter_too_much],
)
@given(
    heading=st.floats(-np.pi, np.pi),
    speed=st.floats(0.0, 16.667),
    v_min=st.sampled_from([0.0, 11.111]),
    push=st.floats(-np.pi, np.pi),
    start_n=st.floats(0.0, 2600.0),
    start_e=st.floats(-1200.0, 1200.0),
)
def test_the_guard_keeps_a_vehicle_out_whatever_the_law_asks(
    heading: float, speed: float, v_min: float, push: float, start_n: float, start_e: float
) -> None:
    """A vehicle anywhere about the U that starts with a free turning circle (the guard's
    precondition, docs/obstacles.md), flown for 90 s with the law replaced by a full-u_max
    push of a fixed direction (often straight into the U), never enters the U grown by its
    margin."""
    field = obstacle_field(polygons=[(U, 30.0)])
    speed = max(speed, v_min)
    pos = np.array([[start_n, start_e]])
    vel = speed * np.array([[np.cos(heading), np.sin(heading)]])
    r = speed**2 / GAINS.u_max
    side = r * np.array([[-np.sin(heading), np.cos(heading)]])
    free = max(clearance(pos + side, field)[0], clearance(pos - side, field)[0])
    assume(free >= r + field.buffer_m)
    u_law = GAINS.u_max * np.array([[np.cos(push), np.sin(push)]])
    active = np.array([True])
    worst = np.inf
    for _ in range(900):
        u, _ = obstacle_terms_reference(pos, vel, u_law, active, v_min, field, GAINS)
        pos, vel = step_point_mass(pos, vel, u, field.dt, v_min, GAINS.v_max, GAINS.u_max)
        worst = min(worst, float(clearance(pos, field)[0]))
    assert worst > 0.0
