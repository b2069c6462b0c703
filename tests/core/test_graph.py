"""Neighbour graph, adjacency weights, hop counts (docs/algorithm.md §4, 7, 8)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial.distance import pdist, squareform

from gcs_alliance.core.graph import (
    adjacency_weight,
    bfs_tree_parents,
    degrees,
    eccentricities,
    hop_counts,
    neighbour_pairs,
)

# A path 0 - 1 - 2 - 3 and an isolated node 4.
PATH = np.array([[0, 1], [1, 2], [2, 3]])


def test_neighbour_pairs_includes_the_radius_and_orders_pairs() -> None:
    x = np.array([[0.0, 0.0], [0.0, 100.0], [0.0, 250.0], [0.0, 100.0]])
    pairs = neighbour_pairs(x, 150.0)
    assert_array_equal(pairs, [[0, 1], [0, 3], [1, 2], [1, 3], [2, 3]])
    assert neighbour_pairs(x, 99.0).tolist() == [[1, 3]]


def test_neighbour_pairs_of_empty_and_single_fleets() -> None:
    assert neighbour_pairs(np.zeros((0, 2)), 10.0).shape == (0, 2)
    assert neighbour_pairs(np.zeros((1, 3)), 10.0).shape == (0, 2)
    assert neighbour_pairs(np.array([[0.0, 0.0], [50.0, 0.0]]), 10.0).shape == (0, 2)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 60), dim=st.sampled_from([2, 3]))
def test_neighbour_pairs_match_the_dense_definition(seed: int, n: int, dim: int) -> None:
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1000, (n, dim))
    pairs = neighbour_pairs(x, 300.0)
    if n < 2:
        assert pairs.shape == (0, 2)
        return
    dense = squareform(pdist(x)) <= 300.0
    expected = np.argwhere(np.triu(dense, k=1))
    assert_array_equal(pairs, expected)


def test_neighbour_pairs_at_5000_vehicles() -> None:
    x = np.random.default_rng(1).uniform(0, 20000, (5000, 2))
    pairs = neighbour_pairs(x, 348.0)
    assert pairs.shape[1] == 2 and np.all(pairs[:, 0] < pairs[:, 1])
    d = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    assert d.max() <= 348.0
    # Expected count: n^2/2 * pi r^2 / area = 11 890, a little less near the edges.
    assert 11_000 < pairs.shape[0] < 11_890


def test_adjacency_weight_values_and_continuity() -> None:
    d_expect, h = 290.0, 0.2
    d = np.array([0.0, 57.9, 58.0, 174.0, 290.0, 290.1, -1.0])
    assert_allclose(adjacency_weight(d, d_expect, h), [1, 1, 1, 0.5, 0, 0, 0], atol=1e-12)
    eps = 1e-7
    assert_allclose(adjacency_weight([h * d_expect - eps], d_expect, h), [1.0], atol=1e-6)
    assert_allclose(adjacency_weight([d_expect - eps], d_expect, h), [0.0], atol=1e-6)
    xs = np.linspace(0.0, 1.2, 1201) * d_expect
    f = adjacency_weight(xs, d_expect, h)
    assert np.all(np.diff(f) <= 1e-12)  # non-increasing
    assert np.max(np.abs(np.diff(f))) < 0.01  # no jump
    assert adjacency_weight(100.0, 290.0, 0.2).shape == ()


def test_adjacency_weight_refuses_bad_parameters() -> None:
    with pytest.raises(ValueError, match="h must be"):
        adjacency_weight([1.0], 10.0, 1.0)
    with pytest.raises(ValueError, match="d_expect"):
        adjacency_weight([1.0], 0.0, 0.2)


def test_hops_degrees_and_eccentricities_of_a_path() -> None:
    assert hop_counts(5, PATH, 0).tolist() == [0, 1, 2, 3, -1]
    assert hop_counts(4, PATH, 2).tolist() == [2, 1, 0, 1]
    assert degrees(5, PATH).tolist() == [1, 2, 2, 1, 0]
    assert eccentricities(4, PATH).tolist() == [3, 2, 2, 3]
    assert np.all(np.isinf(eccentricities(5, PATH)))
    assert eccentricities(1, np.zeros((0, 2), dtype=int)).tolist() == [0.0]
    assert eccentricities(0, np.zeros((0, 2), dtype=int)).shape == (0,)


def test_bfs_tree_parents() -> None:
    pairs = np.array([[0, 1], [0, 2], [1, 3], [2, 3], [3, 4]])
    assert bfs_tree_parents(6, pairs, 0).tolist() == [0, 0, 0, 1, 3, -1]
    assert bfs_tree_parents(6, pairs, 4).tolist() == [1, 3, 3, 4, 4, -1]
    with pytest.raises(ValueError, match="root"):
        bfs_tree_parents(3, pairs[:1], 3)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40))
def test_bfs_tree_is_consistent_with_hop_counts(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1000, (n, 2))
    pairs = neighbour_pairs(x, 250.0)
    hops = hop_counts(n, pairs, 0)
    parents = bfs_tree_parents(n, pairs, 0)
    assert_array_equal(parents < 0, hops < 0)
    for v in np.flatnonzero(hops > 0):
        assert hops[parents[v]] == hops[v] - 1
    ecc = eccentricities(n, pairs)
    if np.all(hops >= 0):
        assert ecc[0] == hops.max()
    else:
        assert np.all(np.isinf(ecc))


@pytest.mark.parametrize("layout", ["clusters", "coincident", "line"])
def test_neighbour_pairs_match_the_dense_definition_for_large_fleets(layout: str) -> None:
    """The KD-tree path on the shapes fleets take: tight clusters with repeated points, every
    vehicle at one place, a long line (the tree is built unbalanced, sliding midpoint)."""
    rng = np.random.default_rng(11)
    if layout == "clusters":
        centres = rng.uniform(0.0, 5000.0, (30, 2))
        x = np.repeat(centres, 20, axis=0) + rng.normal(0.0, 40.0, (600, 2))
        x[::7] = x[1::7][: x[::7].shape[0]]  # some coincident vehicles
    elif layout == "coincident":
        x = np.zeros((300, 2))
    else:
        x = np.column_stack([np.arange(600) * 50.0, np.zeros(600)])
    pairs = neighbour_pairs(x, 120.0)
    expected = np.argwhere(np.triu(squareform(pdist(x)) <= 120.0, k=1))
    assert pairs.shape[0] > x.shape[0]  # dense enough to mean something
    assert_array_equal(pairs, expected)
