"""The point-mass model (docs/algorithm.md §3) and the leaders' navigation (docs/algorithm.md
§8)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_alliance.core.dynamics import clamp_speed, norms, saturate, step_point_mass
from gcs_alliance.core.navigation import GoTo, Heading, Hold, Orbit, nav_velocity

V_MIN, V_MAX, U_MAX = 40 / 3.6, 60 / 3.6, 1.5


def test_saturate_keeps_direction_and_short_vectors() -> None:
    v = np.array([[3.0, 4.0], [0.3, 0.4], [0.0, 0.0]])
    out = saturate(v, 1.0)
    np.testing.assert_allclose(out, [[0.6, 0.8], [0.3, 0.4], [0.0, 0.0]])
    np.testing.assert_allclose(saturate(v, np.array([10.0, 0.1, 1.0]))[1], [0.06, 0.08])


def test_clamp_speed_band_and_stopped_fixed_wing() -> None:
    v = np.array([[30.0, 0.0], [0.0, 5.0], [0.0, 0.0], [0.0, 0.0]])
    hint = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, -1.0], [0.0, 0.0]])
    out = clamp_speed(v, V_MIN, V_MAX, heading_hint=hint)
    np.testing.assert_allclose(norms(out), [V_MAX, V_MIN, V_MIN, V_MIN])
    np.testing.assert_allclose(out[1], [0.0, V_MIN])  # direction kept
    np.testing.assert_allclose(out[2], [0.0, -V_MIN])  # a stopped one takes the hint
    np.testing.assert_allclose(out[3], [V_MIN, 0.0])  # ... or north
    # Multirotors (v_min 0) may stop.
    np.testing.assert_allclose(clamp_speed(v[2:3], 0.0, V_MAX), [[0.0, 0.0]])


@settings(max_examples=100, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 30))
def test_step_respects_both_limits(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-1e3, 1e3, (n, 2))
    vel = clamp_speed(rng.uniform(-20, 20, (n, 2)), V_MIN, V_MAX)
    acc = rng.uniform(-10, 10, (n, 2))
    p2, v2 = step_point_mass(pos, vel, acc, 0.1, V_MIN, V_MAX, U_MAX)
    speed = norms(v2)
    assert np.all(speed <= V_MAX + 1e-9) and np.all(speed >= V_MIN - 1e-9)
    # Semi-implicit Euler: the position advances with the new velocity.
    np.testing.assert_allclose(p2, pos + v2 * 0.1)
    # Inside the band the velocity change is the saturated acceleration times dt.
    dv = v2 - vel
    inside = (norms(vel + saturate(acc, U_MAX) * 0.1) < V_MAX) & (
        norms(vel + saturate(acc, U_MAX) * 0.1) > V_MIN
    )
    assert np.all(norms(dv[inside]) <= U_MAX * 0.1 + 1e-9)


def test_navigation_goals() -> None:
    x = np.array([0.0, 0.0])
    np.testing.assert_allclose(nav_velocity(Heading(math.pi / 2), x, 12.5), [0.0, 12.5], atol=1e-12)
    np.testing.assert_allclose(nav_velocity(GoTo((300.0, 400.0)), x, 12.5), [7.5, 10.0])
    # Hold slows down over the last 2 * speed metres and stops on the point.
    np.testing.assert_allclose(nav_velocity(Hold((10.0, 0.0)), x, 12.5), [5.0, 0.0])
    np.testing.assert_allclose(nav_velocity(Hold((0.0, 0.0)), x, 12.5), [0.0, 0.0], atol=1e-9)
    # On the circle, an orbit flies the tangent: clockwise (+1) north of the centre is east.
    on = nav_velocity(Orbit((0.0, 0.0), 300.0, 1), np.array([300.0, 0.0]), 12.5)
    np.testing.assert_allclose(on, [0.0, 12.5], atol=1e-9)
    ccw = nav_velocity(Orbit((0.0, 0.0), 300.0, -1), np.array([300.0, 0.0]), 12.5)
    np.testing.assert_allclose(ccw, [0.0, -12.5], atol=1e-9)
    # Outside the circle it turns in, inside it turns out; always at the commanded speed.
    out = nav_velocity(Orbit((0.0, 0.0), 300.0, 1), np.array([600.0, 0.0]), 12.5)
    assert out[0] < 0 and math.isclose(float(np.hypot(*out)), 12.5)
    inn = nav_velocity(Orbit((0.0, 0.0), 300.0, 1), np.array([100.0, 0.0]), 12.5)
    assert inn[0] > 0 and math.isclose(float(np.hypot(*inn)), 12.5)


def test_orbit_converges_on_the_point_mass() -> None:
    """A leader flying the orbit field on the point-mass model settles on a steady circle, 4 %
    wide of the radius: the velocity loop (0.5 s^-1) needs a lag of v^2 / (R * 0.5) ~ 1 m/s to
    produce the centripetal acceleration, which the radial correction term balances."""
    pos, vel = np.array([[900.0, -200.0]]), np.array([[0.0, 12.5]])
    goal = Orbit((0.0, 0.0), 300.0, 1)
    radii = []
    for k in range(3000):
        u = saturate(0.5 * (nav_velocity(goal, pos[0], 12.5)[None] - vel), U_MAX)
        pos, vel = step_point_mass(pos, vel, u, 0.1, V_MIN, V_MAX, U_MAX)
        if k > 2000:
            radii.append(float(np.hypot(*pos[0])))
    assert 300.0 <= np.mean(radii) < 300.0 * 1.05
    assert np.ptp(radii) < 1.0
