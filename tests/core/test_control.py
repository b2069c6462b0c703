"""The control law (docs/algorithm.md §8): finite, saturated, dissipative, and the guard keeps
vehicles apart."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_alliance.core.control import ControlGains, Guidance, accelerations, accelerations_reference
from gcs_alliance.core.dynamics import norms, step_point_mass
from gcs_alliance.core.metrics import energy

GAINS = ControlGains()


def _guidance(n: int, offsets: np.ndarray, nav: np.ndarray | None = None) -> Guidance:
    nav_v = np.full((n, 2), np.nan) if nav is None else nav
    return Guidance(
        alliance=np.zeros(n, dtype=np.intp),
        leader=np.zeros(n, dtype=np.intp),
        offsets=offsets,
        nav_velocity=nav_v,
        altitude_m=np.full(n, 100.0),
    )


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    n=st.integers(1, 40),
    spread=st.floats(0.0, 2000.0),
    coincident=st.booleans(),
    seed=st.integers(0, 2**31 - 1),
)
def test_output_is_finite_and_saturated(n: int, spread: float, coincident: bool, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-spread, spread, (n, 2))
    if coincident and n > 1:
        pos[1] = pos[0]  # two vehicles in the same place
    vel = rng.uniform(-20, 20, (n, 2))
    offsets = rng.uniform(-300, 300, (n, 2))
    nav = np.tile([12.5, 0.0], (n, 1))
    g = Guidance(
        alliance=rng.integers(-1, 3, n).astype(np.intp),
        leader=np.zeros(n, dtype=np.intp),
        offsets=offsets,
        nav_velocity=nav,
    )
    u = accelerations(pos, vel, g, GAINS)
    assert u.shape == (n, 2)
    assert np.all(np.isfinite(u))
    assert np.all(norms(u) <= GAINS.u_max * (1 + 1e-9))
    assert np.all(u[g.alliance < 0] == 0.0)


def test_lone_vehicle_leader_only_navigates() -> None:
    g = _guidance(1, np.zeros((1, 2)), nav=np.array([[12.5, 0.0]]))
    u = accelerations(np.zeros((1, 2)), np.array([[10.0, 0.0]]), g, GAINS)
    np.testing.assert_allclose(u, [[GAINS.nav_gain * 2.5, 0.0]])


def test_follower_converges_to_its_slot() -> None:
    """Leader flying north at 12.5 m/s, follower 200 m off its slot: after 200 s of the closed
    loop on the point-mass model the follower sits in its slot at the leader's velocity."""
    pos = np.array([[0.0, 0.0], [-150.0, 250.0]])
    vel = np.array([[12.5, 0.0], [12.5, 0.0]])
    offsets = np.array([[0.0, 0.0], [-80.0, 80.0]])
    nav = np.array([[12.5, 0.0], [np.nan, np.nan]])
    g = _guidance(2, offsets, nav)
    dt = 0.1
    for _ in range(2000):
        u = accelerations(pos, vel, g, GAINS)
        pos, vel = step_point_mass(pos, vel, u, dt, 40 / 3.6, GAINS.v_max, GAINS.u_max)
    np.testing.assert_allclose(pos[1] - pos[0], offsets[1], atol=0.5)
    np.testing.assert_allclose(vel[1], vel[0], atol=0.05)


def test_head_on_pair_is_kept_apart_by_the_guard() -> None:
    """Two vehicles in different alliances flying straight at each other at v_max."""
    pos = np.array([[0.0, 0.0], [2000.0, 0.0]])
    vel = np.array([[16.6, 0.0], [-16.6, 0.0]])
    g = Guidance(
        alliance=np.array([0, 1], dtype=np.intp),
        leader=np.array([0, 1], dtype=np.intp),
        offsets=np.zeros((2, 2)),
        nav_velocity=vel.copy(),
    )
    closest = np.inf
    for _ in range(1500):
        g = Guidance(g.alliance, g.leader, g.offsets, np.array([[16.6, 0.0], [-16.6, 0.0]]))
        u = accelerations(pos, vel, g, GAINS)
        pos, vel = step_point_mass(pos, vel, u, 0.1, 40 / 3.6, GAINS.v_max, GAINS.u_max)
        closest = min(closest, float(np.linalg.norm(pos[0] - pos[1])))
    assert closest > GAINS.d_wing
    assert closest > 0.8 * GAINS.d_safe


@pytest.mark.parametrize("off", [0.0, 2.0])
def test_a_vehicle_not_flown_but_present_is_flown_around(off: float) -> None:
    """A leader at 16.6 m/s straight at (or 2 m beside) a vehicle hovering where another
    client put it (alliance -1, not flown): counted as present, the guard takes the leader
    round it at nearly d_safe (the other gives no way and gets no command); not counted, the
    leader flies through it."""

    def closest(present: np.ndarray | None) -> float:
        pos = np.array([[0.0, 0.0], [1500.0, off]])
        vel = np.array([[16.6, 0.0], [0.0, 0.0]])
        nav = np.array([[16.6, 0.0], [np.nan, np.nan]])
        g = Guidance(np.array([0, -1], dtype=np.intp), np.array([0, -1], dtype=np.intp),
                     np.zeros((2, 2)), nav)  # fmt: skip
        floor = np.array([40 / 3.6, 0.0])
        best = np.inf
        for _ in range(1500):
            u = accelerations(pos, vel, g, GAINS, present=present)
            np.testing.assert_array_equal(u, accelerations_reference(
                pos, vel, g, GAINS, present=present))  # fmt: skip
            assert np.all(u[1] == 0.0)
            pos, vel = step_point_mass(pos, vel, u, 0.1, floor, GAINS.v_max, GAINS.u_max)
            best = min(best, float(np.linalg.norm(pos[0] - pos[1])))
        assert pos[0, 0] > 2400.0  # and on its way
        return best

    assert closest(None) < 2.5  # 0.6 and 2.1 m
    assert closest(np.array([False, True])) > 0.9 * GAINS.d_safe  # 16.5 m


def _head_on_multirotors(gains: ControlGains, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Two leaders of two alliances, on one line, each navigating to the other's side at
    12.5 m/s (multirotors: no speed floor); returns the positions and speeds, (steps, ...)."""
    pos = np.array([[0.0, 0.0], [1000.0, 0.0]])
    vel = np.array([[12.5, 0.0], [-12.5, 0.0]])
    nav = vel.copy()
    g = Guidance(np.array([0, 1], dtype=np.intp), np.array([0, 1], dtype=np.intp),
                 np.zeros((2, 2)), nav)  # fmt: skip
    track, speed = [], []
    for _ in range(int(seconds * 10)):
        u = accelerations(pos, vel, g, gains)
        pos, vel = step_point_mass(pos, vel, u, 0.1, 0.0, gains.v_max, gains.u_max)
        track.append(pos.copy())
        speed.append(np.linalg.norm(vel, axis=1))
    return np.array(track), np.array(speed)


def test_head_on_without_the_dodge_stops_nose_to_nose_and_with_it_passes() -> None:
    """The head-on saddle (docs/obstacles.md): pushed along the line of centres the pair stops
    facing each other and stays stopped (exactly on the line, nothing breaks the symmetry);
    pushed sideways (ours) it passes at speed."""
    track, speed = _head_on_multirotors(replace(GAINS, guard_dodge=False), 200.0)
    gap = track[:, 1, 0] - track[:, 0, 0]
    assert gap.min() > GAINS.d_wing and (gap > 0).all()  # never past each other
    assert (speed[-1000:] < 0.5).all()  # the last 100 s: stopped
    assert np.all(track[:, :, 1] == 0.0)  # on the line throughout
    assert GAINS.d_wing < gap[-1] < GAINS.d_safe
    track, speed = _head_on_multirotors(GAINS, 200.0)
    assert track[-1, 0, 0] > track[-1, 1, 0] + 1000.0  # passed, and far on
    closest = np.linalg.norm(track[:, 0] - track[:, 1], axis=1).min()
    assert closest > 0.8 * GAINS.d_safe and speed.min() > 5.0


@pytest.mark.parametrize("dodge", [True, False])
def test_dead_on_push_is_the_same_in_both_passes(dodge: bool) -> None:
    pos = np.array([[0.0, 0.0], [30.0, 0.0], [500.0, 40.0]])
    vel = np.array([[10.0, 0.0], [-10.0, 0.0], [0.0, 5.0]])
    g = Guidance(np.array([0, 1, 1], dtype=np.intp), np.array([0, 1, 1], dtype=np.intp),
                 np.zeros((3, 2)), vel.copy())  # fmt: skip
    gains = replace(GAINS, guard_dodge=dodge)
    fast = accelerations(pos, vel, g, gains)
    np.testing.assert_allclose(fast, accelerations_reference(pos, vel, g, gains), atol=1e-9)
    # the first vehicle is pushed sideways with the dodge, straight back without it
    assert (abs(fast[0, 1]) > 0.5) == dodge and (fast[0, 0] < -0.5) == (not dodge)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(n=st.integers(2, 8), seed=st.integers(0, 2**31 - 1))
def test_energy_does_not_increase_without_saturation_and_navigation(n: int, seed: int) -> None:
    """docs/algorithm.md §9: with the leader coasting (no navigation), no saturation, no guard and
    a_ij constant (every pair on the plateau d < h d_expect), E(t) is non-increasing up to the
    integration error of semi-implicit Euler at dt = 0.01 s."""
    rng = np.random.default_rng(seed)
    gains = ControlGains(
        separation_guard=False, saturate_output=False, b_repulsion=4.0, d_expect=290.0, h=0.9
    )
    # Slots on a 30 m grid, start within 8 m of them: no pair closer than the 3 m below which
    # the law caps the repulsion (where the force no longer derives from U).
    grid = np.array([(30.0 * (k % 3), 30.0 * (k // 3)) for k in range(n)])
    offsets = grid + rng.uniform(-2, 2, (n, 2))
    pos = offsets + rng.uniform(-6, 6, (n, 2))
    vel = np.array([10.0, 0.0]) + rng.uniform(-2, 2, (n, 2))
    vel[0] = (10.0, 0.0)
    dt = 0.01

    def e(p: np.ndarray, v: np.ndarray) -> float:
        return energy(
            p,
            v,
            offsets,
            0,
            d_expect=gains.d_expect,
            h=gains.h,
            lambda_1=gains.lambda_1,
            lambda_2=gains.lambda_2,
            k_0=gains.k_0,
            a_potential=gains.b_repulsion,
        )

    e0 = e(pos, vel)
    prev = e0
    for _ in range(1500):
        g = _guidance(n, offsets, nav=np.tile(vel[0], (n, 1)))
        u = accelerations(pos, vel, g, gains)
        gaps = np.linalg.norm(pos[:, None] - pos[None], axis=2)
        assert np.all(gaps < gains.h * gains.d_expect)
        pos, vel = step_point_mass(pos, vel, u, dt, 0.0, 1e9, 1e9)
        now = e(pos, vel)
        assert now <= prev + 1e-4 * max(e0, 1.0)
        prev = now
    assert prev < e0
