"""ACPPA, the Ant Colony Pheromone Partitioning Algorithm, and its exact baseline (docs/algorithm.md
§6).

The potential alliance members (PAMs) split into one alliance per active objective
(docs/algorithm.md §5, step 2). UAV i joins alliance k with probability (paper eq. 12)::

    P(i, k) = tau_ik^alpha * eta_ik^beta / sum_k' tau_ik'^alpha * eta_ik'^beta
    tau_ik  = R_k - n_ik            (remaining demand of k as i sees it)
    eta_ik  = 1 / d_ik              (d_ik: distance from i to objective k, clipped >= 1e-6 m)

and draws by roulette (paper Algorithm 1: ``P_random`` in [0, 1), join the first k with
``P_random < sum_{k' <= k} P(i, k')``). The settled decisions of docs/algorithm.md §6 and ours:

- **n_ik** counts the neighbours of i (``|x_j - x_i| <= d_commu``, docs/algorithm.md §4) that are
  currently members of k. i itself is never counted: only PAMs draw, and a PAM is a member of
  no alliance, so "neighbours" (docs/algorithm.md) and "neighbours and itself" coincide.
- ``tau_ik <= 0`` gives ``P(i, k) = 0``; a UAV with every probability 0 stays a PAM.
- **Rounds**: every PAM of an ant draws at once from the previous round's n_ik; then each
  alliance with more than R_k members keeps its R_k nearest (by distance to the objective,
  ties to the lower index) and releases the farthest back to the PAMs. An ant stops when every
  alliance has exactly R_k members, or after ``max_rounds``.
- **Fill (ours)**: an ant that hits the round limit with an alliance short fills it
  deterministically from its remaining PAMs, nearest (PAM, objective) pair first, so that the
  finiteness constraint (docs/algorithm.md §5) holds whenever ``sum R_k <= n``.
- **Too few UAVs (ours)**: when ``sum R_k > n`` the objectives are served in the given order
  (the caller lists them by priority/activation): objective 0 gets ``min(R_0, n)`` UAVs, the next
  what is left, and so on; the result has ``complete=False``. The mission layer decides what to
  do with the shortfall (queue or refuse, docs/algorithm.md §5); this function only never crashes.
- **Ants and pheromone reinforcement (ours)**: each iteration runs ``ants`` independent ants
  (vectorised as one batch, all drawing from the one seeded ``rng``); the best partition by
  (makespan, then total ETA) is kept across iterations. The next iteration draws with
  ``tau_ik * T_ik`` in place of ``tau_ik``, where the pheromone trail ``T`` (n, K) starts at 1
  and is reinforced where the mission time can be won: in the iteration-best partition, the
  alliance k* of the slowest member (ETA ``T_max``) is the bottleneck, and every UAV j outside
  k* with ``ETA_jk* < T_max`` gets ``T_jk*`` doubled. Ants are otherwise nearly greedy
  (``beta = 5`` makes a UAV 2x nearer 32x likelier), so the trail is what lets a UAV give up
  its nearest objective for the one that sets the mission time; reinforcing the best partition
  itself (tried first) left the mean gap at 6-7 %, this rule brings it to about 1 %.
  The trail multiplies the demand term, so a full alliance (``tau_ik <= 0``) still recruits
  nobody.
- **Local search (ours, an ACO "daemon action")**: with ``local_search=True`` (default) the
  best partition is polished by :func:`improve_by_swaps` (best improving exchange of two UAVs'
  places until none is left); sizes do not change and the result is never worse. It takes the
  mean makespan gap from about 1 % to about 0.2 % over 5-50 UAVs and settles the tie-break of
  the paper's scenario (same mission time, less total ETA) that the ants alone find in only
  a third of the seeds. ``local_search=False`` is the ants alone.
- **Defaults by size**: ``ants`` and ``iterations`` default to ``None``, meaning
  :func:`default_effort` (n): 8 ants x 16 iterations up to 100 UAVs (the partition quality
  target, mean makespan gap <= 5 % over 5-50 UAVs), 2 x 2 above 500 UAVs (the speed target,
  N = 1000, K = 10 in <= 100 ms), and 4 x 4 in between. See ``docs/benchmarks.md``.
- Deterministic for a given ``rng`` state.

:func:`exact_min_makespan` is the baseline docs/algorithm.md §6 asks for: the bottleneck assignment
(binary search over the sorted distinct ETAs; feasible when a maximum bipartite matching covers
every one of the ``sum R_k`` slots using only entries <= the threshold), then, among the
bottleneck-optimal assignments, the one with the least total ETA (``linear_sum_assignment``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching
from scipy.spatial.distance import cdist

from gcs_alliance.core.graph import neighbour_pairs

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_MIN_DISTANCE_M = 1e-6
_TRAIL_GROWTH = 2.0  # trail factor per iteration on a bottleneck alliance's faster UAVs


@dataclass(frozen=True)
class Partition:
    """A split of n UAVs into K alliances (docs/algorithm.md §6).

    ``assignment``: ``(n,)`` alliance (objective) index 0..K-1 per UAV, -1 for a UAV that stays
    a PAM. ``makespan_s``: the mission time T, the largest ETA of an assigned UAV (0 when none
    is assigned). ``total_eta_s``: the sum of the assigned UAVs' ETAs. ``complete``: every
    alliance has exactly its required size.
    """

    assignment: IntArray
    makespan_s: float
    total_eta_s: float
    complete: bool


def eta_matrix(positions: ArrayLike, objectives: ArrayLike, v_max: float) -> FloatArray:
    """Earliest time of arrival ``(n, K)`` in seconds: distance / ``v_max`` (docs/algorithm.md §5).

    ``positions``: ``(n, d)`` metres, ``objectives``: ``(K, d)`` metres, ``v_max`` in m/s.
    """
    if not v_max > 0.0:
        raise ValueError(f"v_max must be > 0 m/s, got {v_max}")
    return _distances(positions, objectives) / v_max


def default_effort(n: int) -> tuple[int, int]:
    """Default ``(ants, iterations)`` for a fleet of ``n`` PAMs (see the module docstring)."""
    if n <= 100:
        return 8, 16
    if n <= 500:
        return 4, 4
    return 2, 2


def _distances(positions: ArrayLike, objectives: ArrayLike) -> FloatArray:
    x = np.asarray(positions, dtype=np.float64)
    o = np.asarray(objectives, dtype=np.float64)
    if x.ndim != 2 or o.ndim != 2 or x.shape[1] != o.shape[1]:
        raise ValueError(
            f"positions (n, d) and objectives (K, d) must agree, got {x.shape}, {o.shape}"
        )
    if x.shape[0] == 0 or o.shape[0] == 0:
        return np.zeros((x.shape[0], o.shape[0]))
    return np.asarray(np.maximum(cdist(x, o), _MIN_DISTANCE_M), dtype=np.float64)


def _effective_required(required: ArrayLike, n: int, k: int) -> IntArray:
    """Required sizes, cut in objective order when the fleet is too small (module docstring)."""
    r = np.asarray(required).astype(np.intp, copy=True).reshape(-1)
    if r.shape[0] != k:
        raise ValueError(f"required must have one size per objective ({k}), got {r.shape[0]}")
    if np.any(r < 0):
        raise ValueError(f"required sizes must be >= 0, got {r.tolist()}")
    before = np.concatenate(([0], np.cumsum(r)[:-1]))
    return np.asarray(np.clip(n - before, 0, r), dtype=np.intp)


def _score(eta: FloatArray, assignment: IntArray) -> tuple[float, float]:
    members = np.flatnonzero(assignment >= 0)
    if members.size == 0:
        return 0.0, 0.0
    times = eta[members, assignment[members]]
    return float(times.max()), float(times.sum())


def _partition(eta: FloatArray, assignment: IntArray, required: IntArray) -> Partition:
    makespan, total = _score(eta, assignment)
    sizes = np.bincount(assignment[assignment >= 0], minlength=required.shape[0])
    return Partition(
        assignment=assignment,
        makespan_s=makespan,
        total_eta_s=total,
        complete=bool(np.array_equal(sizes, required)),
    )


def selection_probabilities(
    tau: ArrayLike, distance: ArrayLike, *, alpha: float = 6.0, beta: float = 5.0
) -> FloatArray:
    """Paper eq. (12): ``P(i, k)`` ``(n, K)`` from demand ``tau`` (n, K) and ``distance`` (n, K, m).

    ``tau_ik <= 0`` gives 0; a row whose every ``tau`` is <= 0 is all zeros (the UAV stays a
    PAM). Computed in the log domain, so large sizes or tiny distances do not overflow.
    """
    t = np.asarray(tau, dtype=np.float64)
    d = np.maximum(np.asarray(distance, dtype=np.float64), _MIN_DISTANCE_M)
    return _normalised_weights(t, -beta * np.log(d), alpha)


def _normalised_weights(tau: FloatArray, log_eta_beta: FloatArray, alpha: float) -> FloatArray:
    valid = tau > 0.0
    with np.errstate(divide="ignore"):
        logw = np.where(valid, alpha * np.log(np.where(valid, tau, 1.0)) + log_eta_beta, -np.inf)
    top = logw.max(axis=-1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    w = np.exp(logw - top)
    total = w.sum(axis=-1, keepdims=True)
    out: FloatArray = np.divide(w, total, out=np.zeros_like(w), where=total > 0.0)
    return out


def _roulette(weights: FloatArray, draws: FloatArray) -> IntArray:
    """Algorithm 1: per row, the first k with ``draw < cumulative P``; draws in [0, 1)."""
    cumulative = np.cumsum(weights, axis=1)
    # Scaling the draw by the row total keeps the last cumulative value out of reach of
    # rounding; rows are already normalised, so this is the paper's rule.
    hit = draws[:, None] * cumulative[:, -1:] < cumulative
    return np.asarray(np.argmax(hit, axis=1), dtype=np.intp)


class _Colony:
    """The fixed data of one ACPPA call, and the batched rounds of a set of ants."""

    def __init__(
        self,
        distance: FloatArray,
        required: IntArray,
        pairs: IntArray,
        *,
        alpha: float,
        beta: float,
    ) -> None:
        self.distance = distance
        self.n, self.k = distance.shape
        self.required = required
        p = pairs.reshape(-1, 2)
        both = np.concatenate((p, p[:, ::-1]))
        self.adjacency = csr_matrix(
            (np.ones(both.shape[0]), (both[:, 0], both[:, 1])), shape=(self.n, self.n)
        )
        self.alpha = alpha
        self.log_eta_beta = -beta * np.log(distance)
        # rank[i, k]: place of UAV i among all UAVs by distance to objective k, ties to the
        # lower index; the release keeps the lowest ranks.
        self.rank = np.empty((self.n, self.k), dtype=np.intp)
        order = np.argsort(distance, axis=0, kind="stable")
        np.put_along_axis(self.rank, order, np.arange(self.n)[:, None], axis=0)

    def neighbour_counts(self, choice: IntArray) -> FloatArray:
        """``n_ik`` per ant, ``(n, A, K)``: neighbours of i that are members of k."""
        ants = choice.shape[0]
        ant, uav = np.nonzero(choice >= 0)
        members = np.zeros((self.n, ants * self.k))
        members[uav, ant * self.k + choice[ant, uav]] = 1.0
        counts = np.asarray(self.adjacency @ members)
        return counts.reshape(self.n, ants, self.k)

    def release(self, choice: IntArray) -> None:
        """Alliances over size keep their R_k nearest members; the rest become PAMs again."""
        ant, uav = np.nonzero(choice >= 0)
        k = choice[ant, uav]
        group = ant * self.k + k
        order = np.argsort(group * self.n + self.rank[uav, k])
        group_sorted = group[order]
        population = np.bincount(group_sorted, minlength=choice.shape[0] * self.k)
        starts = np.cumsum(population) - population
        rank = np.arange(order.size) - starts[group_sorted]
        drop = order[rank >= self.required[k[order]]]
        choice[ant[drop], uav[drop]] = -1

    def sizes(self, choice: IntArray) -> IntArray:
        ants = choice.shape[0]
        ant, uav = np.nonzero(choice >= 0)
        flat = ant * self.k + choice[ant, uav]
        return np.bincount(flat, minlength=ants * self.k).reshape(ants, self.k).astype(np.intp)

    def run(
        self, ants: int, trail: FloatArray, rng: np.random.Generator, max_rounds: int
    ) -> IntArray:
        """Run ``ants`` ants for up to ``max_rounds`` rounds; returns choices ``(A, n)``."""
        choice = np.full((ants, self.n), -1, dtype=np.intp)
        active = np.ones(ants, dtype=bool)
        for _ in range(max_rounds):
            ant, uav = np.nonzero((choice < 0) & active[:, None])
            if ant.size == 0:
                break
            tau = self.required[None, :] - self.neighbour_counts(choice)[uav, ant]
            weights = _normalised_weights(tau * trail[uav], self.log_eta_beta[uav], self.alpha)
            can = weights.sum(axis=1) > 0.0
            ant, uav, weights = ant[can], uav[can], weights[can]
            if ant.size == 0:
                break  # nobody can join anything: only the fill can help
            draws = rng.random(ant.size)
            choice[ant, uav] = _roulette(weights, draws)
            self.release(choice)
            active &= ~np.all(self.sizes(choice) == self.required[None, :], axis=1)
            if not active.any():
                break
        return choice

    def fill(self, choice: IntArray) -> None:
        """Fill short alliances from the PAMs, nearest (PAM, objective) pair first (in place)."""
        short = self.required[None, :] - self.sizes(choice)
        for a in np.flatnonzero(short.max(axis=1) > 0):
            need = short[a].copy()
            pams = np.flatnonzero(choice[a] < 0)
            objs = np.flatnonzero(need > 0)
            sub = self.distance[np.ix_(pams, objs)]
            for flat in np.argsort(sub, axis=None, kind="stable"):
                i, j = divmod(int(flat), objs.size)
                if choice[a, pams[i]] < 0 and need[objs[j]] > 0:
                    choice[a, pams[i]] = objs[j]
                    need[objs[j]] -= 1
                    if not need.any():
                        break


def acppa_partition(
    positions: ArrayLike,
    objectives: ArrayLike,
    required: ArrayLike,
    *,
    d_commu: float,
    v_max: float,
    rng: np.random.Generator,
    alpha: float = 6.0,
    beta: float = 5.0,
    ants: int | None = None,
    max_rounds: int = 50,
    iterations: int | None = None,
    local_search: bool = True,
) -> Partition:
    """Partition the PAMs at ``positions`` among ``objectives`` by ACPPA (docs/algorithm.md §6).

    ``positions``: ``(n, d)`` metres of the PAMs; ``objectives``: ``(K, d)`` metres;
    ``required``: ``(K,)`` alliance sizes R_k >= 0; ``d_commu`` in metres (neighbours for
    ``n_ik``); ``v_max`` in m/s (ETA = distance / v_max); ``rng`` the seeded generator, the
    only source of randomness. ``ants`` / ``iterations`` ``None`` -> :func:`default_effort`.
    The decisions the paper leaves open are in the module docstring.
    """
    if not v_max > 0.0:
        raise ValueError(f"v_max must be > 0 m/s, got {v_max}")
    distance = _distances(positions, objectives)
    n, k = distance.shape
    eta = distance / v_max
    need = _effective_required(required, n, k)
    if n == 0 or k == 0 or need.sum() == 0:
        return _partition(eta, np.full(n, -1, dtype=np.intp), _as_required(required, k))
    default_ants, default_iterations = default_effort(n)
    ants = default_ants if ants is None else ants
    iterations = default_iterations if iterations is None else iterations
    if ants < 1 or iterations < 1 or max_rounds < 1:
        raise ValueError("ants, iterations and max_rounds must be >= 1")
    colony = _Colony(distance, need, neighbour_pairs(positions, d_commu), alpha=alpha, beta=beta)
    trail = np.ones((n, k))
    best: IntArray | None = None
    best_key = (np.inf, np.inf)
    for _ in range(iterations):
        choice = colony.run(ants, trail, rng, max_rounds)
        colony.fill(choice)
        keys = [_score(eta, choice[a]) for a in range(ants)]
        leader = min(range(ants), key=keys.__getitem__)
        if keys[leader] < best_key:
            best, best_key = choice[leader].copy(), keys[leader]
        trail = _reinforce(trail, eta, choice[leader])
    assert best is not None
    if local_search:
        best = improve_by_swaps(eta, best)
    return _partition(eta, best, _as_required(required, k))


def improve_by_swaps(
    eta: ArrayLike, assignment: ArrayLike, *, max_steps: int | None = None
) -> IntArray:
    """Local search (ACO daemon action, ours): best improving swap until none is left.

    ``eta``: ``(n, K)`` seconds; ``assignment``: ``(n,)`` as in :class:`Partition`. A move
    exchanges the places of two UAVs in different alliances, or puts a PAM in a member's place
    (the member becomes a PAM); the move taken is the one with the least (makespan, total ETA),
    and only if that strictly improves on the current pair, so alliance sizes never change and
    the result is never worse. Up to 100 UAVs every member is tried as the first of the pair;
    above, the 16 slowest members only (the ones that can shorten the mission time). At most
    ``max_steps`` moves (default ``2 n``). Deterministic (ties go to the lowest indices).
    """
    t_all = np.asarray(eta, dtype=np.float64)
    a = np.asarray(assignment).astype(np.intp, copy=True)
    n = a.shape[0]
    steps = 2 * n if max_steps is None else max_steps
    everyone = np.arange(n)
    for _ in range(steps):
        member = a >= 0
        if not member.any():
            break
        own = np.where(member, t_all[everyone, np.maximum(a, 0)], 0.0)
        ranked = np.where(member, own, -np.inf)
        makespan, total = float(ranked.max()), float(own.sum())
        slow = np.argsort(-ranked, kind="stable")
        first = np.sort(slow[: int(member.sum()) if n <= 100 else min(16, int(member.sum()))])
        # Mission time without i and j: the slowest of the top three that is neither.
        top = np.concatenate((slow[:3], np.full(max(0, 3 - n), -1)))
        top_time = np.array([ranked[x] if x >= 0 else -np.inf for x in top])
        i, j = first[:, None], everyone[None, :]
        rest = np.full((first.size, n), top_time[2])
        for q in (1, 0):
            free = (top[q] != i) & (top[q] != j)
            rest = np.where(free, top_time[q], rest)
        j_member = a[j] >= 0
        i_new = np.where(j_member, t_all[i, np.maximum(a[j], 0)], 0.0)
        j_new = t_all[j, a[i]]
        new_makespan = np.maximum(rest, np.maximum(np.where(j_member, i_new, -np.inf), j_new))
        new_total = total - own[i] - own[j] + i_new + j_new
        valid = a[j] != a[i]
        better = valid & (
            (new_makespan < makespan) | ((new_makespan == makespan) & (new_total < total - 1e-9))
        )
        if not better.any():
            break
        keys_ms = np.where(better, new_makespan, np.inf).ravel()
        keys_tot = np.where(better, new_total, np.inf).ravel()
        pick = int(np.lexsort((keys_tot, keys_ms))[0])
        bi, bj = int(first[pick // n]), pick % n
        a[bi], a[bj] = a[bj], a[bi]
    return a


def _reinforce(trail: FloatArray, eta: FloatArray, iteration_best: IntArray) -> FloatArray:
    """Pheromone update between iterations: the bottleneck alliance calls for faster members.

    ``k*`` is the alliance of the iteration-best partition's slowest member (ETA ``T``); every
    UAV outside ``k*`` that would reach ``k*`` sooner than ``T`` gets its trail on ``k*``
    multiplied by :data:`_TRAIL_GROWTH`. Returns the new ``(n, K)`` trail.
    """
    member = np.flatnonzero(iteration_best >= 0)
    if member.size == 0:
        return trail
    times = eta[member, iteration_best[member]]
    bottleneck = iteration_best[member[np.argmax(times)]]
    faster = (eta[:, bottleneck] < times.max()) & (iteration_best != bottleneck)
    out = trail.copy()
    out[faster, bottleneck] *= _TRAIL_GROWTH
    return out


def _as_required(required: ArrayLike, k: int) -> IntArray:
    return np.asarray(required).astype(np.intp).reshape(k)


def exact_min_makespan(eta: ArrayLike, required: ArrayLike) -> Partition:
    """The exact min-makespan partition of docs/algorithm.md §6's baseline; ``eta``: ``(n, K)`` s.

    Minimises the largest ETA of an assigned UAV, then the total ETA among the minimisers.
    ``required``: ``(K,)`` sizes; when ``sum R_k > n`` the same cut as ACPPA applies (objectives
    in order) and the result has ``complete=False``.
    """
    t = np.asarray(eta, dtype=np.float64)
    if t.ndim != 2:
        raise ValueError(f"eta must have shape (n, K), got {t.shape}")
    n, k = t.shape
    need = _effective_required(required, n, k)
    slot_objective = np.repeat(np.arange(k, dtype=np.intp), need)
    assignment = np.full(n, -1, dtype=np.intp)
    if slot_objective.size == 0:
        return _partition(t, assignment, _as_required(required, k))
    cost = t[:, slot_objective]  # (n, S): one column per place in an alliance
    values = np.unique(cost)
    # A lower bound: objective k cannot do better than its R_k-th nearest UAV.
    floor = max(float(np.sort(t[:, j])[need[j] - 1]) for j in range(k) if need[j] > 0)
    lo, hi = int(np.searchsorted(values, floor)), values.size - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if _covers_every_slot(cost <= values[mid]):
            hi = mid
        else:
            lo = mid + 1
    bottleneck = values[lo]
    big = (float(values[-1]) + 1.0) * (slot_objective.size + 1)
    rows, cols = linear_sum_assignment(np.where(cost <= bottleneck, cost, big))
    assignment[rows] = slot_objective[cols]
    return _partition(t, assignment, _as_required(required, k))


def _covers_every_slot(allowed: NDArray[np.bool_]) -> bool:
    """Whether some matching of UAVs (rows) to slots (columns) uses every slot."""
    if not np.all(allowed.any(axis=0)):
        return False
    match = maximum_bipartite_matching(csr_matrix(allowed.T), perm_type="column")
    return bool(np.all(match >= 0))
