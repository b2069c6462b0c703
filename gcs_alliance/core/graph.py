"""Neighbour graph, adjacency weights and hop counts (docs/algorithm.md §4, 7 and 8).

- :func:`neighbour_pairs`: j is a neighbour of i when ``|x_j - x_i| <= radius`` (docs/algorithm.md
  §4, radius = d_commu), found with a KD-tree so that N = 5000 costs milliseconds, never an N x N
  matrix. Pairs are returned once each, ``i < j``, sorted.
- :func:`adjacency_weight`: the bump function ``f`` of docs/algorithm.md §8 (paper eq. 14-15).
- :func:`hop_counts`, :func:`eccentricities`, :func:`degrees`, :func:`bfs_tree_parents`: the
  undirected communication graph given as ``(P, 2)`` pairs over nodes ``0 .. n-1``; BFS hop
  counts are the "guided links number" of ICCM (docs/algorithm.md §7) and the BFS tree from a leader
  is what the communications count uses (docs/algorithm.md §4).
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import breadth_first_order, shortest_path
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_DENSE_MAX = 40  # up to this many vehicles, test every pair instead of building a KD-tree
_ECCENTRICITY_CHUNK = 512  # BFS sources per batch: bounds memory at 512 * n floats


@functools.lru_cache(maxsize=_DENSE_MAX + 1)
def _upper_pairs(n: int) -> tuple[IntArray, IntArray]:
    """``np.triu_indices(n, 1)``, cached: the small-fleet path asks for it every control step."""
    i, j = np.triu_indices(n, k=1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i.astype(np.intp), j.astype(np.intp)


def neighbour_pairs(positions: ArrayLike, radius: float, *, sort: bool = True) -> IntArray:
    """All pairs ``(i, j)``, ``i < j``, with ``|x_i - x_j| <= radius``; shape ``(P, 2)``.

    ``positions``: ``(n, d)`` metres; ``radius`` in metres. Rows sorted lexicographically
    unless ``sort`` is False (the control step does not need the order, and sorting costs
    four times the tree search at N = 1000).
    """
    x = np.asarray(positions, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"positions must have shape (n, d), got {x.shape}")
    if x.shape[0] < 2 or radius < 0.0:
        return np.zeros((0, 2), dtype=np.intp)
    if x.shape[0] <= _DENSE_MAX:
        # Small fleets: every pair at once is cheaper than building a tree (already sorted).
        i, j = _upper_pairs(x.shape[0])
        d = x[i] - x[j]
        near = np.einsum("ij,ij->i", d, d) <= radius * radius
        return np.stack([i[near], j[near]], axis=1).astype(np.intp)
    # Sliding-midpoint splits, no node shrinking: ~2/3 of the default build + query time for a
    # fleet's clustered layout (benchmarks/bench_control.py); the same pairs, exactly.
    tree = cKDTree(x, balanced_tree=False, compact_nodes=False)
    found = tree.query_pairs(float(radius), output_type="ndarray")
    pairs: IntArray = found if found.dtype == np.intp else found.astype(np.intp)
    if pairs.shape[0] == 0:
        return pairs.reshape(0, 2)
    if not sort:
        return pairs
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return np.ascontiguousarray(pairs[order])


def adjacency_weight(distance: ArrayLike, d_expect: float, h: float) -> FloatArray:
    """docs/algorithm.md §8's ``a_ij = f(d_ij / d_expect)``, elementwise over ``distance`` (metres).

    ``f(xi) = 1`` for ``0 <= xi < h``, ``(1 + cos(pi (xi - h) / (1 - h))) / 2`` for
    ``h <= xi <= 1``, 0 otherwise (including negative xi). Continuous at ``h`` (value 1) and
    at 1 (value 0). Needs ``d_expect > 0`` and ``0 <= h < 1``.
    """
    if not d_expect > 0.0:
        raise ValueError(f"d_expect must be > 0 m, got {d_expect}")
    if not 0.0 <= h < 1.0:
        raise ValueError(f"h must be in [0, 1), got {h}")
    xi = np.asarray(distance, dtype=np.float64) / d_expect
    bump = 0.5 * (1.0 + np.cos(np.pi * (xi - h) / (1.0 - h)))
    out = np.where((xi >= h) & (xi <= 1.0), bump, 0.0)
    return np.where((xi >= 0.0) & (xi < h), 1.0, out)


def _csgraph(n: int, pairs: ArrayLike) -> csr_matrix:
    p = np.asarray(pairs, dtype=np.intp).reshape(-1, 2)
    if p.size and (p.min() < 0 or p.max() >= n):
        raise ValueError(f"pairs reference nodes outside 0..{n - 1}")
    data = np.ones(p.shape[0], dtype=np.float64)
    graph = coo_matrix((data, (p[:, 0], p[:, 1])), shape=(n, n)).tocsr()
    graph.sum_duplicates()
    return graph


def degrees(n: int, pairs: ArrayLike) -> IntArray:
    """Number of links of each node, ``(n,)`` (each pair listed once)."""
    p = np.asarray(pairs, dtype=np.intp).reshape(-1, 2)
    return np.bincount(p.ravel(), minlength=n).astype(np.intp)


def hop_counts(n: int, pairs: ArrayLike, source: int) -> IntArray:
    """BFS hops from ``source`` to every node, ``(n,)``; -1 where unreachable, 0 at the source."""
    if not 0 <= source < n:
        raise ValueError(f"source {source} outside 0..{n - 1}")
    dist = shortest_path(_csgraph(n, pairs), directed=False, unweighted=True, indices=source)
    out = np.full(n, -1, dtype=np.intp)
    ok = np.isfinite(dist)
    out[ok] = dist[ok].astype(np.intp)
    return out


def eccentricities(n: int, pairs: ArrayLike) -> FloatArray:
    """Largest hop count from each node to any other node, ``(n,)`` floats.

    ``inf`` for every node when the graph is disconnected (some node is unreachable);
    0 for ``n == 1``. BFS from every node in batches (``O(n * (n + P))`` time).
    """
    if n == 0:
        return np.zeros(0)
    graph = _csgraph(n, pairs)
    out = np.empty(n)
    for start in range(0, n, _ECCENTRICITY_CHUNK):
        idx = np.arange(start, min(n, start + _ECCENTRICITY_CHUNK))
        dist = shortest_path(graph, directed=False, unweighted=True, indices=idx)
        out[idx] = dist.reshape(idx.size, n).max(axis=1)
    return out


def bfs_tree_parents(n: int, pairs: ArrayLike, root: int) -> IntArray:
    """Parent of each node in the BFS tree from ``root``, ``(n,)``.

    ``parents[root] == root``; -1 for nodes not reachable from ``root``. Among equally short
    routes the parent is the one BFS (visiting neighbours in index order) reaches first.
    """
    if not 0 <= root < n:
        raise ValueError(f"root {root} outside 0..{n - 1}")
    _, pred = breadth_first_order(
        _csgraph(n, pairs), root, directed=False, return_predecessors=True
    )
    parents = np.asarray(pred, dtype=np.intp)
    parents[parents < 0] = -1
    parents[root] = root
    return parents
