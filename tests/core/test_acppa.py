"""ACPPA and the exact min-makespan baseline (docs/algorithm.md §6)."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal
from numpy.typing import ArrayLike

from gcs_alliance.core.acppa import (
    Partition,
    _roulette,
    acppa_partition,
    default_effort,
    eta_matrix,
    exact_min_makespan,
    improve_by_swaps,
    selection_probabilities,
)

V_MAX = 16.667
D_COMMU = 348.0
PAPER_START = np.array([(0, 0), (0, 100), (0, 200), (100, 0), (200, 0)], dtype=float)
PAPER_OBJECTIVES = np.array([(3000, 1700), (1800, 3000)], dtype=float)


def run(
    positions: ArrayLike, objectives: ArrayLike, required: ArrayLike, seed: int = 0, **kw: Any
) -> Partition:
    return acppa_partition(
        positions,
        objectives,
        required,
        d_commu=D_COMMU,
        v_max=V_MAX,
        rng=np.random.default_rng(seed),
        **kw,
    )


@st.composite
def fleets(draw: st.DrawFn, fits: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """5-50 UAVs and 1-5 objectives in a 4 km box, sizes summing to <= n (or > n)."""
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(5, 50))
    k = draw(st.integers(1, 5))
    rng = np.random.default_rng(seed)
    positions = rng.uniform(0, 4000, (n, 2))
    objectives = rng.uniform(0, 4000, (k, 2))
    total = int(rng.integers(k, n + 1)) if fits else int(rng.integers(n + 1, 2 * n + k + 1))
    required = rng.multinomial(total - k, np.ones(k) / k) + 1
    return positions, objectives, required


def sizes(p: Partition, k: int) -> list[int]:
    return np.bincount(p.assignment[p.assignment >= 0], minlength=k).tolist()


def test_eta_is_distance_over_v_max() -> None:
    eta = eta_matrix([[0.0, 0.0], [30.0, 40.0]], [[0.0, 0.0], [0.0, 100.0]], 10.0)
    assert_allclose(eta, [[1e-7, 10.0], [5.0, np.hypot(30, 60) / 10.0]])
    with pytest.raises(ValueError, match="v_max"):
        eta_matrix([[0.0, 0.0]], [[1.0, 1.0]], 0.0)


def test_selection_probability_hand_computed_2x2() -> None:
    tau = np.array([[3.0, 2.0], [0.0, 2.0]])
    distance = np.array([[100.0, 200.0], [100.0, 200.0]])
    p = selection_probabilities(tau, distance, alpha=6.0, beta=5.0)
    # Row 0: 3^6 / 100^5 = 7.29e-8 and 2^6 / 200^5 = 2e-10, so P = 729/731 and 2/731.
    assert_allclose(p[0], [729 / 731, 2 / 731], rtol=1e-12)
    # Row 1: tau <= 0 gives 0 (a full alliance recruits nobody).
    assert_allclose(p[1], [0.0, 1.0])
    linear = selection_probabilities([[1.0, 1.0]], [[1.0, 2.0]], alpha=1.0, beta=1.0)
    assert_allclose(linear, [[2 / 3, 1 / 3]])
    assert_array_equal(selection_probabilities([[0.0, -1.0]], [[1.0, 1.0]]), [[0.0, 0.0]])


def test_selection_probability_survives_huge_sizes_and_zero_distances() -> None:
    p = selection_probabilities([[5000.0, 1.0]], [[0.0, 1e6]])
    assert np.all(np.isfinite(p)) and p[0, 0] == pytest.approx(1.0)


def test_roulette_is_algorithm_1() -> None:
    w = np.tile([0.2, 0.3, 0.5], (6, 1))
    draws = np.array([0.0, 0.1, 0.2, 0.49, 0.5, 0.999999])
    assert _roulette(w, draws).tolist() == [0, 0, 1, 1, 2, 2]
    skip_zero = np.tile([0.0, 1.0], (2, 1))
    assert _roulette(skip_zero, np.array([0.0, 0.5])).tolist() == [1, 1]


def test_paper_scenario_equals_the_exact_partition() -> None:
    exact = exact_min_makespan(eta_matrix(PAPER_START, PAPER_OBJECTIVES, V_MAX), [3, 2])
    assert exact.complete
    assert sizes(exact, 2) == [3, 2]
    for seed in range(10):
        p = run(PAPER_START, PAPER_OBJECTIVES, [3, 2], seed=seed)
        assert_array_equal(p.assignment, exact.assignment)
        assert p.makespan_s == pytest.approx(exact.makespan_s)
        assert p.total_eta_s == pytest.approx(exact.total_eta_s)
    # sysid 1 (apex) to A; sysids 2, 3 to B; sysids 4, 5 to A.
    assert exact.assignment.tolist() == [0, 1, 1, 0, 0]
    assert exact.makespan_s == pytest.approx(np.hypot(3000, 1700) / V_MAX)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(fleet=fleets())
def test_partition_meets_every_size_and_is_reproducible(
    fleet: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    positions, objectives, required = fleet
    k = objectives.shape[0]
    p = run(positions, objectives, required, seed=7)
    assert p.complete
    assert p.assignment.shape == (positions.shape[0],)
    assert p.assignment.min() >= -1 and p.assignment.max() < k
    assert sizes(p, k) == required.tolist()  # one alliance per UAV, exact sizes
    again = run(positions, objectives, required, seed=7)
    assert_array_equal(again.assignment, p.assignment)
    assert again.makespan_s == p.makespan_s
    exact = exact_min_makespan(eta_matrix(positions, objectives, V_MAX), required)
    assert exact.complete and sizes(exact, k) == required.tolist()
    assert p.makespan_s >= exact.makespan_s - 1e-9
    eta = eta_matrix(positions, objectives, V_MAX)
    members = p.assignment >= 0
    assert p.makespan_s == pytest.approx(eta[members, p.assignment[members]].max())
    assert p.total_eta_s == pytest.approx(eta[members, p.assignment[members]].sum())


@settings(max_examples=25, deadline=None, derandomize=True)
@given(fleet=fleets())
def test_ants_alone_meet_every_size_too(fleet: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    positions, objectives, required = fleet
    p = run(positions, objectives, required, seed=3, local_search=False, max_rounds=3)
    assert p.complete and sizes(p, objectives.shape[0]) == required.tolist()


def test_different_seeds_may_differ_but_each_is_reproducible() -> None:
    rng = np.random.default_rng(5)
    positions = rng.uniform(0, 4000, (40, 2))
    objectives = rng.uniform(0, 4000, (4, 2))
    required = [8, 8, 8, 8]
    kw = {"local_search": False, "ants": 1, "iterations": 1}
    results = {
        tuple(run(positions, objectives, required, seed=s, **kw).assignment) for s in range(8)
    }
    assert len(results) > 1
    for s in range(3):
        a = run(positions, objectives, required, seed=s, **kw).assignment
        assert_array_equal(a, run(positions, objectives, required, seed=s, **kw).assignment)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(fleet=fleets(fits=False))
def test_too_few_uavs_fill_objectives_in_order(
    fleet: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    positions, objectives, required = fleet
    n, k = positions.shape[0], objectives.shape[0]
    p = run(positions, objectives, required)
    assert not p.complete
    expected = np.clip(n - np.concatenate(([0], np.cumsum(required)[:-1])), 0, required)
    assert sizes(p, k) == expected.tolist()
    exact = exact_min_makespan(eta_matrix(positions, objectives, V_MAX), required)
    assert not exact.complete and sizes(exact, k) == expected.tolist()


def test_spare_uavs_stay_pams_and_lone_cases() -> None:
    positions = np.array([[0.0, 0.0], [0.0, 10.0], [5000.0, 0.0]])
    p = run(positions, [[0.0, 5.0]], [2])
    assert p.assignment.tolist() == [0, 0, -1] and p.complete
    empty = run(np.zeros((0, 2)), [[1.0, 1.0]], [1])
    assert empty.assignment.shape == (0,) and not empty.complete
    none_needed = run(positions, [[1.0, 1.0]], [0])
    assert none_needed.assignment.tolist() == [-1, -1, -1] and none_needed.complete
    assert none_needed.makespan_s == 0.0
    no_objective = run(positions, np.zeros((0, 2)), np.zeros(0, dtype=int))
    assert no_objective.complete and no_objective.assignment.tolist() == [-1, -1, -1]


def test_uav_on_an_objective_gives_finite_numbers() -> None:
    positions = np.array([[100.0, 100.0], [100.0, 100.0], [0.0, 0.0]])
    p = run(positions, [[100.0, 100.0], [0.0, 0.0]], [2, 1])
    assert p.assignment.tolist() == [0, 0, 1]
    assert np.isfinite(p.makespan_s) and p.makespan_s == pytest.approx(1e-6 / V_MAX)


def test_bad_required_sizes_are_refused() -> None:
    with pytest.raises(ValueError, match=">= 0"):
        run(PAPER_START, PAPER_OBJECTIVES, [3, -1])
    with pytest.raises(ValueError, match="one size per objective"):
        run(PAPER_START, PAPER_OBJECTIVES, [3])


def brute_force(eta: np.ndarray, required: list[int]) -> tuple[float, float]:
    n, k = eta.shape
    best = (np.inf, np.inf)
    for choice in itertools.product(range(-1, k), repeat=n):
        a = np.array(choice)
        if np.bincount(a[a >= 0], minlength=k).tolist() != required:
            continue
        t = eta[a >= 0, a[a >= 0]]
        best = min(best, (float(t.max()) if t.size else 0.0, float(t.sum())))
    return best


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), k=st.integers(1, 3))
def test_exact_baseline_matches_brute_force(seed: int, n: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    eta = rng.integers(1, 8, (n, k)).astype(float)  # small integers: many ties
    required = rng.multinomial(int(rng.integers(0, n + 1)), np.ones(k) / k).tolist()
    exact = exact_min_makespan(eta, required)
    assert exact.complete and sizes(exact, k) == required
    makespan, total = brute_force(eta, required)
    assert exact.makespan_s == pytest.approx(makespan)
    assert exact.total_eta_s == pytest.approx(total)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(fleet=fleets())
def test_swaps_keep_sizes_and_never_worsen(
    fleet: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    positions, objectives, required = fleet
    eta = eta_matrix(positions, objectives, V_MAX)
    rough = run(positions, objectives, required, local_search=False, ants=1, iterations=1)
    polished = improve_by_swaps(eta, rough.assignment)
    k = objectives.shape[0]
    assert np.bincount(polished[polished >= 0], minlength=k).tolist() == required.tolist()
    members = polished >= 0
    t = eta[members, polished[members]]
    assert (t.max(), t.sum()) <= (rough.makespan_s, rough.total_eta_s + 1e-9)


def test_default_effort_depends_on_size() -> None:
    assert default_effort(5) == (8, 16)
    assert default_effort(300) == (4, 4)
    assert default_effort(1000) == (2, 2)
