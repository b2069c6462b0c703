"""Formation, safety and communication metrics (docs/algorithm.md §4 and §9)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from gcs_alliance.core.graph import adjacency_weight
from gcs_alliance.core.metrics import (
    communications_count,
    energy,
    formation_error,
    mean_pair_formation_error,
    min_separation,
    velocity_disagreement,
)

D_COMMU = 348.0
GAINS = {"d_expect": 290.0, "h": 0.2, "lambda_1": 0.5, "lambda_2": 5.0, "k_0": 0.1}


def test_formation_error_hand_computed() -> None:
    x = [[0.0, 0.0], [10.0, 0.0]]
    p = [[0.0, 0.0], [8.0, 0.0]]
    assert formation_error(x, p) == pytest.approx(4.0)  # 2 m, both orders
    assert mean_pair_formation_error(x, p) == pytest.approx(2.0)
    x3 = [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]
    p3 = [[0.0, 0.0], [10.0, 0.0], [0.0, 0.0]]
    assert formation_error(x3, p3) == pytest.approx(40.0)  # pairs 0, 10, 10, twice
    assert mean_pair_formation_error(x3, p3) == pytest.approx(40.0 / 6.0)


def test_formation_error_ignores_a_common_translation_and_small_groups() -> None:
    p = np.random.default_rng(0).uniform(-100, 100, (7, 3))
    assert formation_error(p + np.array([500.0, -20.0, 3.0]), p) == pytest.approx(0.0, abs=1e-9)
    assert mean_pair_formation_error([[1.0, 2.0]], [[0.0, 0.0]]) == 0.0
    assert formation_error(np.zeros((0, 2)), np.zeros((0, 2))) == 0.0
    with pytest.raises(ValueError, match="same shape"):
        formation_error([[0.0, 0.0]], [[0.0, 0.0], [1.0, 1.0]])


def test_formation_error_in_blocks_matches_the_dense_sum() -> None:
    rng = np.random.default_rng(3)
    x, p = rng.normal(size=(600, 2)), rng.normal(size=(600, 2))
    assert formation_error(x, p) == pytest.approx(2.0 * pdist(x - p).sum(), rel=1e-10)


def test_velocity_disagreement_hand_computed() -> None:
    v = [[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]
    assert velocity_disagreement(v) == pytest.approx(4.0 * np.sqrt(2.0))
    assert velocity_disagreement([[12.5, 0.0]] * 4) == 0.0


def test_min_separation() -> None:
    assert min_separation([[0.0, 0.0], [3.0, 4.0], [10.0, 10.0]]) == pytest.approx(5.0)
    assert min_separation([[1.0, 1.0]]) == float("inf")
    assert min_separation(np.zeros((0, 3))) == float("inf")
    assert min_separation([[1.0, 1.0], [1.0, 1.0]]) == 0.0


@settings(max_examples=30, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 80), dim=st.sampled_from([2, 3]))
def test_min_separation_matches_brute_force(seed: int, n: int, dim: int) -> None:
    x = np.random.default_rng(seed).uniform(0, 1000, (n, dim))
    assert min_separation(x) == pytest.approx(pdist(x).min())


def test_min_separation_at_5000() -> None:
    x = np.random.default_rng(2).uniform(0, 20000, (5000, 2))
    assert min_separation(x) == pytest.approx(pdist(x).min())


def test_energy_hand_computed_pair() -> None:
    x = [[0.0, 0.0], [100.0, 0.0]]
    v = [[10.0, 0.0], [12.0, 0.0]]
    p = [[0.0, 0.0], [90.0, 0.0]]
    e = energy(x, v, p, 0, a_potential=5.0, **GAINS)
    a = 0.5 * (1.0 + np.cos(np.pi * (100.0 / 290.0 - 0.2) / 0.8))
    u = 2.5 * (1.0 / 100.0 - 1.0 / 290.0) ** 2
    # xbar = (0, 10): consensus 0.5/2 * a * 100 (the pair once); vbar = (0, 2): 1/2 * 4;
    # pinning 0.1/2 * 100; repulsion 5 * U (the pair once).
    assert e == pytest.approx(25.0 * a + 2.0 + 5.0 + 5.0 * u, rel=1e-12)
    assert a == pytest.approx(float(adjacency_weight(100.0, 290.0, 0.2)))


def test_energy_is_zero_in_formation_beyond_d_expect() -> None:
    x = np.array([[0.0, 0.0], [300.0, 0.0], [0.0, 300.0]])
    v = np.tile([12.5, 3.0], (3, 1))
    assert energy(x + 7.0, v, x, 1, a_potential=5.0, **GAINS) == pytest.approx(0.0)


def test_energy_of_coincident_members_is_finite() -> None:
    x = [[0.0, 0.0], [0.0, 0.0]]
    e = energy(x, [[0.0, 0.0]] * 2, x, 0, a_potential=5.0, **GAINS)
    assert np.isfinite(e) and e > 1e10
    with pytest.raises(ValueError, match="leader index"):
        energy(x, x, x, 2, a_potential=5.0, **GAINS)


def test_communications_with_a_leader_follow_the_bfs_tree() -> None:
    line = np.array([[0.0, 0.0], [0.0, 300.0], [0.0, 600.0]])
    assert communications_count(line, [0, 0, 0], [1, 1, 1], D_COMMU) == 2
    # The same alliance without a leader: each hears its neighbours, 1 + 2 + 1.
    assert communications_count(line, [0, 0, 0], [-1, -1, -1], D_COMMU) == 4
    # A complete graph of 5 with a leader: 4; without one: 5 * 4 = 20.
    v = np.array([(0, 0), (0, 100), (0, 200), (100, 0), (200, 0)], dtype=float)
    assert communications_count(v, [0] * 5, [0] * 5, D_COMMU) == 4
    assert communications_count(v, [0] * 5, [-1] * 5, D_COMMU) == 20


def test_communications_across_alliances_and_cut_off_members() -> None:
    x = np.array(
        [
            [0.0, 0.0],  # 0: alliance 0, leader
            [0.0, 300.0],  # 1: alliance 0
            [0.0, 150.0],  # 2: alliance 1, leader; hears 0 and 1 but they are not its own
            [5000.0, 0.0],  # 3: alliance 1, cut off from its leader
            [5000.0, 300.0],  # 4: alliance 1, cut off, hears 3
            [9000.0, 0.0],  # 5: no alliance
            [9000.0, 100.0],  # 6: no alliance
        ]
    )
    alliance = [0, 0, 1, 1, 1, -1, -1]
    leader = [0, 0, 2, 2, 2, -1, -1]
    # 1 follows 0 (1); 3 and 4 hear each other (2); 5 and 6 have no alliance (0).
    assert communications_count(x, alliance, leader, D_COMMU) == 3
    # Counting the unallied as one leaderless group: 5 and 6 hear each other (2).
    assert communications_count(x, alliance, leader, D_COMMU, count_unallied=True) == 5
    assert communications_count(np.zeros((0, 2)), [], [], D_COMMU) == 0
    with pytest.raises(ValueError, match="one entry per vehicle"):
        communications_count(x, alliance[:3], leader, D_COMMU)
