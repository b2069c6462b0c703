"""Formation and safety metrics (docs/algorithm.md §4 and §9, paper Definition 2 and eq. 21-23).

- :func:`formation_error`: ``sum_{i != j} |(x_i - x_j) - (p_i - p_j)|`` over ordered pairs
  (each unordered pair counts twice, as the paper's sum is written); metres.
- :func:`mean_pair_formation_error`: that sum over ``m (m - 1)``, the per-pair mean reported as
  ``final_formation_error_m``.
- :func:`velocity_disagreement`: ``sum_{i != j} |v_i - v_j|`` over ordered pairs; m/s.
- :func:`min_separation`: the smallest distance between two vehicles (KD-tree, cheap at
  N = 5000); must stay above D_wing.
- :func:`energy`: E(t) of docs/algorithm.md §9 for one alliance.
- :func:`communications_count`: the paper's Fig. 7 count of docs/algorithm.md §4.

Pairwise sums are computed in row blocks, so memory stays ``O(block * m)``, not ``O(m^2)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from gcs_alliance.core.dynamics import norms
from gcs_alliance.core.graph import adjacency_weight, degrees, neighbour_pairs

FloatArray = NDArray[np.float64]

_BLOCK = 256
_MIN_DISTANCE_M = 1e-6


def _as_rows(values: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(values, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"{name} must have shape (m, d), got {a.shape}")
    return a


_PDIST_MIN = 64  # below, pdist's per-call overhead (~50 us) exceeds the broadcast's work
_PDIST_MAX = 3000  # pdist's condensed matrix: 36 MB at 3000 rows


def _ordered_pair_distance_sum(e: FloatArray) -> float:
    """``sum_{i != j} |e_i - e_j|`` for the rows of ``e`` (m, d)."""
    if _PDIST_MIN <= e.shape[0] <= _PDIST_MAX:
        # scipy's C loop over the m (m - 1) / 2 pairs; each counts twice in the ordered sum.
        return 2.0 * float(pdist(e).sum())
    total = 0.0
    for start in range(0, e.shape[0], _BLOCK):
        block = e[start : start + _BLOCK]
        diff = block[:, None, :] - e[None, :, :]
        total += float(np.sqrt(np.einsum("ijk,ijk->ij", diff, diff)).sum())
    return total


def formation_error(positions: ArrayLike, offsets: ArrayLike) -> float:
    """``sum_{i != j} |(x_i - x_j) - (p_i - p_j)|`` in metres (docs/algorithm.md §9).

    ``positions``: ``(m, d)`` metres of the alliance's members; ``offsets``: their desired
    relative positions ``p_i``, ``(m, d)``, in the same (mission) frame.
    """
    x, p = _as_rows(positions, "positions"), _as_rows(offsets, "offsets")
    if x.shape != p.shape:
        raise ValueError(f"positions {x.shape} and offsets {p.shape} must have the same shape")
    return _ordered_pair_distance_sum(x - p)


def mean_pair_formation_error(positions: ArrayLike, offsets: ArrayLike) -> float:
    """:func:`formation_error` divided by the number of ordered pairs ``m (m - 1)``; 0 if m < 2."""
    m = int(np.asarray(positions).shape[0])
    if m < 2:
        return 0.0
    return formation_error(positions, offsets) / (m * (m - 1))


def velocity_disagreement(velocities: ArrayLike) -> float:
    """``sum_{i != j} |v_i - v_j|`` in m/s over the members' velocities ``(m, d)``."""
    return _ordered_pair_distance_sum(_as_rows(velocities, "velocities"))


def min_separation(positions: ArrayLike) -> float:
    """Smallest distance in metres between any two of ``positions`` ``(n, d)``; inf if n < 2."""
    x = _as_rows(positions, "positions")
    if x.shape[0] < 2:
        return float("inf")
    distance, _ = cKDTree(x).query(x, k=2)
    return float(distance[:, 1].min())


def energy(
    positions: ArrayLike,
    velocities: ArrayLike,
    offsets: ArrayLike,
    leader: int,
    *,
    d_expect: float,
    h: float,
    lambda_1: float,
    lambda_2: float,
    k_0: float,
    a_potential: float,
) -> float:
    """E(t) of docs/algorithm.md §9 for ONE alliance of m members (paper eq. 21-23 with our k_0).

    ``E = sum_i [ lambda_1/2 sum_{j != i} a_ij |xbar_i - xbar_j|^2 + 1/2 |vbar_i|^2
    + k_0/2 |xbar_i|^2 + lambda_2 sum_{j != i} U(d_ij) ]`` with
    ``xbar_i = x_i - x_L - (p_i - p_L)``, ``vbar_i = v_i - v_L`` (L = ``leader``, an index into
    the members), ``a_ij = f(d_ij / d_expect)`` (docs/algorithm.md §8) and
    ``U(d) = a_potential/2 (1/d - 1/d_expect)^2`` for ``d < d_expect``, else 0.
    Each unordered pair counts once (the ordered double sum halved): that is the form whose
    time derivative along the control law of docs/algorithm.md §8 is ``-k_v sum_i |vbar_i|^2 <= 0``
    (the Laplacian quadratic form x^T L x / 2 = 1/4 sum_i sum_j a_ij |x_i - x_j|^2); read with
    each pair twice, the written sum would not be a Lyapunov function of the law (our reading).
    Distances are clipped to >= 1e-6 m so that coincident members give a large, finite E.
    ``positions``, ``velocities``, ``offsets``: ``(m, d)``, SI units; ``d_expect`` metres.
    """
    x, v = _as_rows(positions, "positions"), _as_rows(velocities, "velocities")
    p = _as_rows(offsets, "offsets")
    if not x.shape == v.shape == p.shape:
        raise ValueError(f"shapes differ: positions {x.shape}, velocities {v.shape}, {p.shape}")
    if not 0 <= leader < x.shape[0]:
        raise ValueError(f"leader index {leader} outside 0..{x.shape[0] - 1}")
    xbar = x - x[leader] - (p - p[leader])
    vbar = v - v[leader]
    total = 0.5 * float(np.einsum("ij,ij->", vbar, vbar))
    total += 0.5 * k_0 * float(np.einsum("ij,ij->", xbar, xbar))
    pairs = neighbour_pairs(x, d_expect)  # a_ij and U vanish beyond d_expect
    if pairs.shape[0]:
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.maximum(norms(x[i] - x[j]), _MIN_DISTANCE_M)
        a = adjacency_weight(d, d_expect, h)
        gap = xbar[i] - xbar[j]
        consensus = float(np.sum(a * np.einsum("ij,ij->i", gap, gap)))
        close = d < d_expect
        potential = float(np.sum(0.5 * a_potential * (1.0 / d[close] - 1.0 / d_expect) ** 2))
        total += 0.5 * lambda_1 * consensus + lambda_2 * potential
    return total


def communications_count(
    positions: ArrayLike,
    alliance_id: ArrayLike,
    leader_index: ArrayLike,
    d_commu: float,
    *,
    count_unallied: bool = False,
    pairs: ArrayLike | None = None,
) -> int:
    """The number of broadcasts received in one time step (docs/algorithm.md §4, paper Fig. 7).

    ``positions``: ``(n, d)`` metres of every vehicle; ``alliance_id``: ``(n,)`` alliance per
    vehicle, -1 for none; ``leader_index``: ``(n,)`` index (into the n vehicles) of each
    vehicle's leader, itself for a leader, -1 for none; ``d_commu`` in metres.

    Links exist between vehicles of the same alliance within ``d_commu``. A follower that the
    leader reaches along these links (the BFS tree from the leader) counts one: it receives the
    guided message from its parent. Any other vehicle of an alliance (no leader, or cut off
    from it) counts one per neighbour it hears in its alliance. Vehicles with no alliance (-1:
    no alliance, or lost) count nothing; with ``count_unallied=True`` (ours) they are treated
    as one leaderless group instead, each counting one per unallied neighbour.
    ``pairs``: neighbour pairs within some radius >= ``d_commu`` when the caller already has
    them (the control tick does), so that they are not searched again.
    """
    x = _as_rows(positions, "positions")
    group = np.asarray(alliance_id).astype(np.intp).reshape(-1)
    lead = np.asarray(leader_index).astype(np.intp).reshape(-1)
    n = x.shape[0]
    if group.shape[0] != n or lead.shape[0] != n:
        raise ValueError("alliance_id and leader_index need one entry per vehicle")
    if n == 0:
        return 0
    if pairs is None:
        links = neighbour_pairs(x, d_commu)
    else:
        links = np.asarray(pairs, dtype=np.intp).reshape(-1, 2)
        gap = x[links[:, 0]] - x[links[:, 1]]
        links = links[np.einsum("ij,ij->i", gap, gap) <= d_commu * d_commu]
    same = group[links[:, 0]] == group[links[:, 1]]
    if not count_unallied:
        same &= group[links[:, 0]] >= 0
    links = links[same]
    component = _components(n, links)
    everyone = np.arange(n)
    is_leader = (lead == everyone) & (group >= 0)
    led_components = np.zeros(n, dtype=bool)
    led_components[component[is_leader]] = True
    guided = led_components[component] & (group >= 0)
    followers = int(np.count_nonzero(guided & ~is_leader))
    hearing = int(degrees(n, links)[~guided].sum())
    return followers + hearing


_PROPAGATION_MAX_LINKS = 5000


def _components(n: int, links: NDArray[np.intp]) -> NDArray[np.intp]:
    """Connected-component label of each node, ``(n,)`` (the smallest index in it).

    Min-label propagation with pointer jumping (each pass O(P), passes <= the diameter): for the
    small graphs of a control step far cheaper than building a sparse matrix; scipy's
    ``connected_components`` above ``_PROPAGATION_MAX_LINKS`` links."""
    label = np.arange(n, dtype=np.intp)
    if links.shape[0] == 0:
        return label
    if links.shape[0] > _PROPAGATION_MAX_LINKS:
        graph = coo_matrix((np.ones(links.shape[0]), (links[:, 0], links[:, 1])), shape=(n, n))
        _, comp = connected_components(graph, directed=False)
        return np.asarray(comp, dtype=np.intp)
    i, j = links[:, 0], links[:, 1]
    while True:
        low = np.minimum(label[i], label[j])
        new = label.copy()
        np.minimum.at(new, i, low)
        np.minimum.at(new, j, low)
        new = new[new]
        if np.array_equal(new, label):
            return label
        label = new
