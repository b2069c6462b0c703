"""ICCM, the Information Concentration Competition Mechanism (docs/algorithm.md §7, paper eq. 13).

Inside one alliance of m members, member i's information concentration is::

    W_i = sigma_1 * z_i + sigma_2 / g_i

with z_i its degree in the alliance's communication graph (members within ``d_commu`` of each other,
docs/algorithm.md §4) and g_i its eccentricity in that graph (the largest number of hops for a
message from i to reach a member, BFS). The member with the largest W_i leads.

Decisions (docs/algorithm.md §7, and ours where marked):

- sigma_1 = sigma_2 = 1 by default.
- Ties (W within 1e-9) go to the most central member, the smallest sum of distances to the
  other members (within 1e-6 m), then to the lowest id (sysid).
- A member not connected to the rest of its alliance cannot lead: its W is ``-inf``.
  **Ours**: "the rest" is the largest connected component (all components of the largest size
  when several tie); g_i is then the eccentricity inside that component. When the alliance is
  connected this is exactly eq. 13; when it has split, the bigger part still elects a leader
  instead of nobody (every eccentricity of a disconnected graph is infinite).
- A lone member (no one to reach, g_i = 0) has ``1 / g_i`` taken as 0; an alliance of one
  is its own leader.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import cdist

from gcs_alliance.core.graph import degrees, eccentricities, neighbour_pairs

FloatArray = NDArray[np.float64]

W_TIE = 1e-9
DISTANCE_TIE_M = 1e-6


def concentration(
    positions: ArrayLike, d_commu: float, sigma_1: float = 1.0, sigma_2: float = 1.0
) -> FloatArray:
    """``W_i`` of eq. (13) for each member, ``(m,)``; ``-inf`` for a member that cannot lead.

    ``positions``: ``(m, d)`` metres of the alliance's members; ``d_commu`` in metres.
    """
    x = np.asarray(positions, dtype=np.float64)
    m = x.shape[0]
    if m == 0:
        return np.zeros(0)
    pairs = neighbour_pairs(x, d_commu)
    z = degrees(m, pairs).astype(np.float64)
    graph = coo_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    _, label = connected_components(graph, directed=False)
    size = np.bincount(label)
    main = size[label] == size.max()
    g = np.zeros(m)
    for component in np.unique(label[main]):
        members = np.flatnonzero(label == component)
        inside = np.isin(pairs[:, 0], members) & np.isin(pairs[:, 1], members)
        local = np.searchsorted(members, pairs[inside])
        g[members] = eccentricities(members.size, local)
    guided = np.divide(sigma_2, g, out=np.zeros(m), where=g > 0.0)
    w = sigma_1 * z + guided
    w[~main] = -np.inf
    return w


def elect_leader(
    positions: ArrayLike,
    ids: ArrayLike,
    d_commu: float,
    sigma_1: float = 1.0,
    sigma_2: float = 1.0,
) -> int:
    """Index (into the members) of the alliance's information leader (docs/algorithm.md §7).

    ``positions``: ``(m, d)`` metres, ``m >= 1``; ``ids``: ``(m,)`` ints (sysids) for the last
    tie-break; ``d_commu`` in metres. Argmax of :func:`concentration`, ties as in the module
    docstring.
    """
    x = np.asarray(positions, dtype=np.float64)
    sysid = np.asarray(ids).reshape(-1)
    m = x.shape[0]
    if m == 0:
        raise ValueError("an alliance needs at least one member to elect a leader")
    if sysid.shape[0] != m:
        raise ValueError(f"ids must have one entry per member ({m}), got {sysid.shape[0]}")
    if m == 1:
        return 0
    w = concentration(x, d_commu, sigma_1, sigma_2)
    best = np.flatnonzero(w >= w.max() - W_TIE)
    if best.size > 1:
        spread = cdist(x[best], x).sum(axis=1)
        best = best[spread <= spread.min() + DISTANCE_TIE_M]
    return int(best[np.argmin(sysid[best])])
