"""The compiled control step and step metrics equal their numpy statements (core/kernels.py
against control.accelerations_reference and tick.tick_metrics_reference), on random fleets
with every awkward case: coincident and lone vehicles, uncontrolled ones, leaders without a
navigation velocity, several alliances, pairs from a larger radius than d_commu."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_alliance.core.control import (
    ControlGains,
    Guidance,
    accelerations,
    accelerations_reference,
    pair_radius,
)
from gcs_alliance.core.graph import neighbour_pairs
from gcs_alliance.core.phases import Decision, FleetSnapshot, Phase
from gcs_alliance.core.tick import tick_metrics, tick_metrics_reference

GAINS = ControlGains()
VARIANTS = {
    "shipped": GAINS,
    "guard off": dataclasses.replace(GAINS, separation_guard=False),
    "unsaturated": dataclasses.replace(GAINS, saturate_output=False),
    "neighbour consensus": dataclasses.replace(GAINS, velocity_consensus="neighbours"),
    "tight": dataclasses.replace(GAINS, d_expect=120.0, d_commu=150.0, d_safe=30.0, h=0.0),
}


def _fleet(
    seed: int, n: int, spread: float, k: int
) -> tuple[np.ndarray, np.ndarray, Guidance, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-spread, spread, (n, 2))
    if n >= 3:
        pos[1] = pos[0]  # coincident pair
        pos[2] = pos[0] + [1e-4, 0.0]  # nearly coincident
    vel = rng.uniform(-17.0, 17.0, (n, 2))
    if n >= 4:
        vel[3] = 0.0  # stopped
    alliance = rng.integers(-1, k, n).astype(np.intp)
    leader = np.full(n, -1, dtype=np.intp)
    for a in range(k):
        members = np.flatnonzero(alliance == a)
        if members.size and rng.random() < 0.9:  # now and then an alliance without a leader
            leader[members] = members[rng.integers(members.size)]
    nav = rng.uniform(-15.0, 15.0, (n, 2))
    nav[rng.random(n) < 0.2] = np.nan  # leaders with no navigation target
    guidance = Guidance(
        alliance=alliance,
        leader=leader,
        offsets=rng.uniform(-400.0, 400.0, (n, 2)),
        nav_velocity=nav,
        altitude_m=np.full(n, 100.0),
    )
    v_min = rng.choice([0.0, 40 / 3.6], n)
    return pos, vel, guidance, v_min


@settings(max_examples=120, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 120),
    spread=st.sampled_from([5.0, 60.0, 300.0, 2000.0]),
    k=st.integers(1, 5),
    variant=st.sampled_from(sorted(VARIANTS)),
    present=st.sampled_from([None, 0.5, 1.0]),
)
def test_control_kernel_equals_numpy_law(
    seed: int, n: int, spread: float, k: int, variant: str, present: float | None
) -> None:
    """``present``: None, or the share of the vehicles not flown (alliance -1) whose position
    the guard counts (one that left, was released or is being prepared again)."""
    gains = VARIANTS[variant]
    pos, vel, g, v_min = _fleet(seed, n, spread, k)
    here = None if present is None else np.random.default_rng(seed + 2).random(n) < present
    pairs = neighbour_pairs(pos, pair_radius(gains), sort=False)
    got = accelerations(pos, vel, g, gains, pairs, v_min, present=here)
    want = accelerations_reference(pos, vel, g, gains, pairs, v_min, present=here)
    assert got.shape == (n, 2)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    assert np.all(got[g.alliance < 0] == 0.0)


def test_control_kernel_scalar_speed_floor_and_own_pairs() -> None:
    pos, vel, g, _ = _fleet(7, 60, 400.0, 3)
    got = accelerations(pos, vel, g, GAINS, None, 40 / 3.6)
    want = accelerations_reference(pos, vel, g, GAINS, None, 40 / 3.6)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    assert np.count_nonzero(np.linalg.norm(got, axis=1) > 0.0) > 30  # not a trivial fleet


@settings(max_examples=120, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 120),
    spread=st.sampled_from([60.0, 300.0, 2000.0]),
    k=st.integers(1, 5),
    radius_scale=st.sampled_from([1.0, 1.3]),
    dead=st.floats(0.0, 0.5),
    present=st.booleans(),
)
def test_metrics_kernel_equals_metric_functions(
    seed: int, n: int, spread: float, k: int, radius_scale: float, dead: float, present: bool
) -> None:
    pos, vel, g, _ = _fleet(seed, n, spread, k)
    rng = np.random.default_rng(seed + 1)
    alive = rng.random(n) >= dead
    here = (rng.random(n) < 0.5) if present else None  # not flown, position current
    snap = FleetSnapshot(12.0, np.arange(1, n + 1), pos, vel, alive, here)
    decision = Decision(Phase.CRUISE, g, (), k, tuple(range(k)))
    pairs = neighbour_pairs(pos, GAINS.d_commu * radius_scale, sort=False)
    got = tick_metrics(snap, decision, GAINS, pairs)
    want = tick_metrics_reference(snap, decision, GAINS, pairs)
    assert got.communications == want.communications
    assert np.isclose(got.formation_error_m, want.formation_error_m, rtol=1e-9, atol=1e-9)
    assert got.min_separation_m == want.min_separation_m or np.isclose(
        got.min_separation_m, want.min_separation_m, rtol=1e-12
    )
    without = tick_metrics(snap, decision, GAINS, None)
    assert without.communications == want.communications
    assert np.isclose(without.min_separation_m, want.min_separation_m, rtol=1e-12)


def test_min_separation_counts_a_vehicle_present_but_not_flown() -> None:
    """Two flown vehicles 100 m apart, a third not flown (it left) 5 m from one: the step's
    minimum separation is 5 m once the third is counted as present, 100 m without."""
    pos = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 5.0]])
    alive = np.array([True, True, False])
    g = Guidance(np.array([0, 0, -1], dtype=np.intp), np.array([0, 0, -1], dtype=np.intp),
                 np.zeros((3, 2)), np.full((3, 2), np.nan))  # fmt: skip
    decision = Decision(Phase.CRUISE, g, (), 1, (0,))
    ids = np.arange(1, 4)
    for here, want in ((None, 100.0), (np.array([True, True, True]), 5.0)):
        snap = FleetSnapshot(1.0, ids, pos, np.zeros((3, 2)), alive, here)
        for m in (
            tick_metrics(snap, decision, GAINS),
            tick_metrics_reference(snap, decision, GAINS),
        ):
            assert m.min_separation_m == pytest.approx(want)
