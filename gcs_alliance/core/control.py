"""The improved artificial-potential-field consensus law (docs/algorithm.md §8, paper eq. 14-20),
with the pinning term, the separation guard and the leader's navigation that docs/algorithm.md §8
adds to it.

Everything works over the neighbour pairs found by a KD-tree (never an N x N matrix).
:func:`accelerations` runs the law as one compiled pass over the pairs
(:mod:`gcs_alliance.core.kernels`); :func:`formation_terms`, :func:`separation_guard` and
:func:`accelerations_reference` state the same law as numpy array operations, which the tests
hold the kernel to (see ``docs/benchmarks.md`` for the speeds).

Array conventions: ``positions``, ``velocities``: (n, 2) NED horizontal, metres and m/s;
accelerations returned as (n, 2) m/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs_alliance.core.dynamics import FloatArray, clamp_speed, norms, saturate
from gcs_alliance.core.graph import adjacency_weight, neighbour_pairs
from gcs_alliance.core.obstacles import ObstacleField, signed_distance

IntArray = NDArray[np.intp]
_TINY = 1e-9


@dataclass(frozen=True)
class ControlGains:
    """Parameters of the control law; defaults are the reference mission's (docs/algorithm.md §10).

    ``nav_gain`` (s^-1) is the leader's velocity-tracking gain (navigation, docs/algorithm.md §8).
    ``b_repulsion`` is the force gain of eq. (17) (the paper's b); the potential gain a only enters
    the energy metric (docs/algorithm.md §8). ``velocity_consensus``: ``"leader"`` is eq. (20)
    (``-k_v (v_i - v_L)``), ``"neighbours"`` eq. (19) (``-k_v sum_j a_ij (v_i - v_j)``).
    """

    d_expect: float = 290.0
    d_commu: float = 348.0
    h: float = 0.2
    lambda_1: float = 0.5
    lambda_2: float = 5.0
    b_repulsion: float = 4.0
    k_v: float = 1.0
    k_0: float = 0.1
    u_max: float = 1.5
    v_max: float = 60 / 3.6
    d_wing: float = 6.0
    d_safe: float = 18.0
    nav_gain: float = 0.5
    velocity_consensus: Literal["leader", "neighbours"] = "leader"
    separation_guard: bool = True
    saturate_output: bool = True
    #: A pair on a dead-on collision course is pushed sideways (True, ours: the escape from the
    #: head-on saddle, docs/obstacles.md) or along the line of centres (False: the paper's
    #: law with escape off, as a plain repulsion pushes; the two formations stop nose to nose)
    guard_dodge: bool = True

    @property
    def guard_horizon_s(self) -> float:
        """Look-ahead of the separation guard: the time to change velocity by v_max at u_max."""
        return self.v_max / self.u_max

    @property
    def guard_radius(self) -> float:
        """Pairs farther apart than this cannot come within d_safe inside the horizon."""
        return self.d_safe + 2.0 * self.v_max * self.guard_horizon_s


@dataclass(frozen=True)
class Guidance:
    """What the mission phase machine tells the control law, per vehicle (shapes (n,) / (n, 2)).

    ``alliance``: alliance index of each vehicle, -1 for a vehicle that is not controlled (lost).
    ``leader``: index (into the same arrays) of each vehicle's information leader; a leader points
    at itself. ``offsets``: the formation slot p_i in the mission frame (only differences within an
    alliance matter). ``nav_velocity``: the velocity each leader should fly (docs/algorithm.md §8,
    navigation); ignored for followers. ``altitude_m``: the altitude to hold. ``navigating``
    (n,) bool, or empty for none: followers flying their own ``nav_velocity`` this period (a
    follower's escape, docs/obstacles.md); the law treats them as leaders (``law_leader``)
    while ``leader`` and ``is_leader`` keep naming the alliance's leader.
    """

    alliance: IntArray
    leader: IntArray
    offsets: FloatArray
    nav_velocity: FloatArray
    altitude_m: FloatArray = field(default_factory=lambda: np.zeros(0))
    navigating: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def is_leader(self) -> NDArray[np.bool_]:
        out: NDArray[np.bool_] = (self.leader == np.arange(self.leader.size)) & (self.alliance >= 0)
        return out

    @property
    def law_leader(self) -> IntArray:
        """``leader`` as the control law reads it: a navigating follower points at itself."""
        if not self.navigating.size or not self.navigating.any():
            return self.leader
        rows = np.flatnonzero(self.navigating)
        out = self.leader.copy()
        out[rows] = rows
        return out


def _rows(a: FloatArray, index: IntArray) -> FloatArray:
    """``a[index]`` for an (n, 2) array: ``np.take`` is ~9x faster than fancy indexing for
    thousands of pairs, fancy indexing cheaper for a handful (take's call overhead)."""
    if index.size < 256:
        small: FloatArray = a[index]
        return small
    out: FloatArray = np.take(a, index, axis=0)
    return out


def _pair_sum(n: int, i: IntArray, j: IntArray, terms: FloatArray) -> FloatArray:
    """sum over pairs of ``terms`` (P, 2) into row i and minus it into row j: (n, 2)."""
    if not i.size:
        return np.zeros((n, 2))
    # One bincount over the 2n (vehicle, axis) cells instead of four over n.
    cells = np.concatenate([2 * i, 2 * i + 1, 2 * j, 2 * j + 1])
    weights = np.concatenate([terms[:, 0], terms[:, 1], -terms[:, 0], -terms[:, 1]])
    sums: FloatArray = np.bincount(cells, weights=weights, minlength=2 * n).astype(np.float64)
    return sums.reshape(n, 2)


def formation_terms(
    positions: FloatArray,
    velocities: FloatArray,
    guidance: Guidance,
    gains: ControlGains,
    pairs: IntArray,
) -> FloatArray:
    """The consensus law of eq. (20) for followers, navigation for leaders (no guard, no
    saturation). ``pairs``: (P, 2) neighbour pairs within d_commu, any alliance."""
    n = positions.shape[0]
    alliance, leader, offsets = guidance.alliance, guidance.law_leader, guidance.offsets
    same = alliance[pairs[:, 0]] == alliance[pairs[:, 1]]
    same &= alliance[pairs[:, 0]] >= 0
    i, j = pairs[same, 0], pairs[same, 1]
    dx = _rows(positions, i) - _rows(positions, j)  # x_i - x_j
    dist = norms(dx)
    a_ij = adjacency_weight(dist, gains.d_expect, gains.h)
    # Position coordination: -lambda_1 sum_j a_ij [(x_i - x_j) - (p_i - p_j)], eq. (20),
    # and anti-collision, eq. (16)-(17): lambda_2 b (1/d - 1/d_expect) / d^2 along
    # (x_i - x_j), pushing i away from j, for d < d_expect; summed over pairs in one pass.
    # The distance is floored at D_wing / 2 so that coincident vehicles get a large, finite
    # push (along no direction when exactly coincident).
    dc = np.maximum(dist, gains.d_wing * 0.5)
    push = np.where(
        dist < gains.d_expect,
        gains.lambda_2 * gains.b_repulsion * (1.0 / dc - 1.0 / gains.d_expect) / dc**2,
        0.0,
    ) / np.maximum(dist, _TINY)
    terms = (push - gains.lambda_1 * a_ij)[:, None] * dx
    terms += (gains.lambda_1 * a_ij)[:, None] * (_rows(offsets, i) - _rows(offsets, j))
    u = _pair_sum(n, i, j, terms)
    controlled = alliance >= 0
    lead_idx = np.where(leader >= 0, leader, np.arange(n))
    # Velocity coordination.
    if gains.velocity_consensus == "leader":
        u -= gains.k_v * (velocities - _rows(velocities, lead_idx))
    else:
        dv = _rows(velocities, i) - _rows(velocities, j)
        u -= gains.k_v * _pair_sum(n, i, j, a_ij[:, None] * dv)
    # Pinning to the leader (ours, docs/algorithm.md §8): -k_0 (x_i - x_L - (p_i - p_L)).
    u -= gains.k_0 * (positions - _rows(positions, lead_idx) - (offsets - _rows(offsets, lead_idx)))
    # Leaders navigate (docs/algorithm.md §8): a saturated velocity-tracking term; no consensus.
    is_leader = (leader == np.arange(n)) & controlled
    if np.any(is_leader):
        nav = np.nan_to_num(guidance.nav_velocity[is_leader] - velocities[is_leader])
        u[is_leader] = saturate(gains.nav_gain * nav, gains.u_max)
    u[~controlled] = 0.0
    return u


def separation_guard(
    positions: FloatArray,
    velocities: FloatArray,
    gains: ControlGains,
    pairs: IntArray,
    active: NDArray[np.bool_],
    present: NDArray[np.bool_] | None = None,
) -> FloatArray:
    """Avoidance accelerations (n, 2) for every pair, any alliance (docs/algorithm.md §8, ours).

    For each pair within the guard radius the closest approach is predicted from the relative
    position and velocity over the horizon T = v_max / u_max. When it falls below d_safe each
    vehicle is pushed away from the other's predicted position with u_max * threat * urgency,
    threat = 2 (d_safe - d_ca) / (d_safe - d_wing) capped at 1, urgency = 1 - (t_in / T)^2 with
    t_in the time the pair enters d_safe (0 when already inside).
    A head-on pair closing at 2 v_max is seen at the guard radius d_safe + 2 v_max T, i.e. T
    seconds before contact, while clearing d_safe sideways at u_max takes sqrt(2 d_safe / u_max)
    (4.9 s with the reference numbers), so closing speeds up to 2 v_max are handled.

    ``active``: the flown vehicles; ``present`` (None: none): vehicles not flown whose position
    is current (one that left, was released or is being prepared again). A pair of a flown
    vehicle and such a one is guarded too, the flown one pushed twice as hard (the other does
    not give way); the other's push is not used. A vehicle neither flown nor present (lost:
    its position is not known) is in no pair.
    """
    n = positions.shape[0]
    if pairs.shape[0] == 0:
        return np.zeros((n, 2))
    here = active if present is None else active | present
    a, b = pairs[:, 0], pairs[:, 1]
    ok = here[a] & here[b] & (active[a] | active[b])
    i, j = pairs[ok, 0], pairs[ok, 1]
    one_sided = ~(active[i] & active[j])
    r = _rows(positions, j) - _rows(positions, i)
    w = _rows(velocities, j) - _rows(velocities, i)
    ww = np.einsum("ij,ij->i", w, w)
    horizon = gains.guard_horizon_s
    t_ca = np.where(ww > _TINY, -np.einsum("ij,ij->i", r, w) / np.maximum(ww, _TINY), 0.0)
    t_ca = np.clip(t_ca, 0.0, horizon)
    c = r + w * t_ca[:, None]
    d_ca = norms(c)
    threat = np.clip(2.0 * (gains.d_safe - d_ca) / (gains.d_safe - gains.d_wing), 0.0, 1.0)
    # Urgency from the time the pair enters d_safe, not from the closest approach: a slow
    # approach whose closest point lies beyond the horizon is still a threat once it is near.
    rr = np.einsum("ij,ij->i", r, r)
    rw = np.einsum("ij,ij->i", r, w)
    disc = np.maximum(rw * rw - ww * (rr - gains.d_safe**2), 0.0)
    t_enter = np.where(rr <= gains.d_safe**2, 0.0, (-rw - np.sqrt(disc)) / np.maximum(ww, _TINY))
    t_enter = np.clip(np.minimum(t_enter, t_ca), 0.0, horizon)
    urgency = 1.0 - (t_enter / horizon) ** 2
    mag = gains.u_max * threat * urgency
    hit = mag > 0.0
    if not np.any(hit):
        return np.zeros((n, 2))
    mag = np.where(one_sided, 2.0 * mag, mag)
    i, j, c, w, d_ca, mag = i[hit], j[hit], c[hit], w[hit], d_ca[hit], mag[hit]
    direction = np.empty_like(c)
    sep = d_ca > 1e-3
    direction[sep] = c[sep] / d_ca[sep, None]
    # Dead-on collision course: dodge sideways, perpendicular to the relative velocity (or,
    # without the dodge, along the line of centres: ControlGains.guard_dodge).
    if gains.guard_dodge:
        perp = np.stack([-w[~sep, 1], w[~sep, 0]], axis=1)
    else:
        perp = _rows(positions, j[~sep]) - _rows(positions, i[~sep])
    pn = norms(perp)
    perp[pn < _TINY] = (1.0, 0.0)
    direction[~sep] = perp / np.maximum(norms(perp), _TINY)[:, None]
    push = direction * mag[:, None]  # i must move along -direction, j along +direction
    return -_pair_sum(n, i, j, push)


def _feasible(
    accel: FloatArray, velocities: FloatArray, v_min: ArrayLike, v_max: float
) -> FloatArray:
    """Turn, rather than brake or speed up, a vehicle already at its speed floor or ceiling.

    The along-track part of ``accel`` that the speed clamp would discard (slowing below v_min,
    speeding above v_max) is moved into the cross-track direction, keeping the magnitude.
    """
    speed = norms(velocities)
    unit = velocities / np.maximum(speed, _TINY)[:, None]
    along = np.einsum("ij,ij->i", accel, unit)
    at_floor = (speed <= np.asarray(v_min, dtype=np.float64) * 1.01) & (along < 0.0)
    at_ceiling = (speed >= v_max * 0.99) & (along > 0.0)
    blocked = (at_floor | at_ceiling) & (speed > _TINY)
    if not np.any(blocked):
        return accel
    out = accel.copy()
    cross = accel[blocked] - along[blocked, None] * unit[blocked]
    cn = norms(cross)
    mag = norms(accel[blocked])
    # Head-on along the track: no side is preferred; turn right (a fixed convention).
    right = np.stack([-unit[blocked, 1], unit[blocked, 0]], axis=1)
    side = np.where(
        cn[:, None] > 1e-6 * np.maximum(mag, _TINY)[:, None],
        cross / np.maximum(cn, _TINY)[:, None],
        right,
    )
    out[blocked] = side * mag[:, None]
    return out


def pair_radius(gains: ControlGains) -> float:
    """The neighbour radius one control step needs: d_commu, or the guard radius if larger."""
    return max(gains.d_commu, gains.guard_radius if gains.separation_guard else 0.0)


def accelerations(
    positions: FloatArray,
    velocities: FloatArray,
    guidance: Guidance,
    gains: ControlGains,
    pairs: IntArray | None = None,
    v_min: ArrayLike = 0.0,
    obstacles: ObstacleField | None = None,
    present: NDArray[np.bool_] | None = None,
) -> FloatArray:
    """The commanded acceleration of every vehicle, (n, 2) m/s^2 (docs/algorithm.md §8).

    Formation and navigation terms, then the separation guard with priority within the u_max
    budget: ``u = g + sat(u_form, u_max - |g|)`` with ``g = sat(guard, u_max)``. Finite for
    coincident or lone vehicles. Vehicles with ``alliance == -1`` get 0. ``pairs``: the
    neighbour pairs within :func:`pair_radius`, when the caller already has them. ``v_min``
    (scalar or (n,)): the speed floor, so that the guard turns a vehicle flying at a speed
    limit instead of asking it for a speed it cannot fly.

    Computed in one compiled pass over the pairs (:func:`gcs_alliance.core.kernels
    .control_step`); :func:`accelerations_reference` is the same law in numpy array
    operations, the statement the tests hold the kernel to.

    ``obstacles``: the no-fly zones; their repulsion and the turning-circle guard
    (:func:`obstacle_terms_reference`, docs/obstacles.md) then act on every controlled
    vehicle after the law above, in a second compiled pass (``obstacle_kernels.obstacle_step``).

    ``present``: vehicles not flown whose position is current, which the separation guard
    keeps the flown ones clear of (:func:`separation_guard`); None: none.
    """
    n = positions.shape[0]
    if n == 0:
        return np.zeros((0, 2))
    if pairs is None:
        pairs = neighbour_pairs(positions, pair_radius(gains), sort=False)
    here = guidance.alliance >= 0
    if present is not None:
        here = here | present
    # numba: imported on first use, not by every command
    from gcs_alliance.core import kernels, obstacle_kernels

    # A writable copy: a read-only view (what broadcast_to gives) is another numba signature,
    # compiled again at the first tick instead of by kernels.warm_up.
    floor = np.array(np.broadcast_to(np.asarray(v_min, dtype=np.float64), (n,)))

    out: FloatArray = kernels.control_step(
        np.ascontiguousarray(positions, dtype=np.float64),
        np.ascontiguousarray(velocities, dtype=np.float64),
        np.ascontiguousarray(guidance.alliance, dtype=np.intp),
        np.ascontiguousarray(guidance.law_leader, dtype=np.intp),
        np.ascontiguousarray(guidance.offsets, dtype=np.float64),
        np.ascontiguousarray(guidance.nav_velocity, dtype=np.float64),
        floor,
        np.ascontiguousarray(pairs, dtype=np.intp).reshape(-1, 2),
        np.ascontiguousarray(here, dtype=np.bool_),
        gains.d_expect,
        gains.d_commu,
        gains.h,
        gains.lambda_1,
        gains.lambda_2,
        gains.b_repulsion,
        gains.k_v,
        gains.k_0,
        gains.u_max,
        gains.v_max,
        gains.d_wing,
        gains.d_safe,
        gains.nav_gain,
        gains.velocity_consensus == "neighbours",
        gains.separation_guard,
        gains.saturate_output,
        gains.guard_dodge,
    )
    if obstacles is not None and obstacles.count and gains.saturate_output:
        out, _ = obstacle_kernels.obstacle_step(
            np.ascontiguousarray(positions, dtype=np.float64),
            np.ascontiguousarray(velocities, dtype=np.float64),
            out,
            np.ascontiguousarray(guidance.alliance >= 0),
            floor,
            obstacles.circles,
            obstacles.vertices,
            obstacles.starts,
            obstacles.margins,
            obstacles.bounds,
            obstacles.influence_m,
            obstacles.gain,
            obstacles.buffer_m,
            gains.u_max,
            gains.v_max,
            obstacles.dt,
            obstacles.repulsion,
            obstacles.guard,
        )
    return out


def accelerations_reference(
    positions: FloatArray,
    velocities: FloatArray,
    guidance: Guidance,
    gains: ControlGains,
    pairs: IntArray | None = None,
    v_min: ArrayLike = 0.0,
    obstacles: ObstacleField | None = None,
    present: NDArray[np.bool_] | None = None,
) -> FloatArray:
    """:func:`accelerations` in numpy array operations over the pairs (docs/algorithm.md §8): the
    readable statement of the law, and the oracle the compiled kernel is tested against.

    Formation and navigation terms, then the separation guard with priority within the u_max
    budget: ``u = g + sat(u_form, u_max - |g|)`` with ``g = sat(guard, u_max)``. Finite for
    coincident or lone vehicles. Vehicles with ``alliance == -1`` get 0. ``pairs``: the
    neighbour pairs within :func:`pair_radius`, when the caller already has them. ``v_min``
    (scalar or (n,)): the speed floor, so that the guard turns a vehicle flying at a speed
    limit instead of asking it for a speed it cannot fly.
    """
    n = positions.shape[0]
    if n == 0:
        return np.zeros((0, 2))
    if pairs is None:
        pairs = neighbour_pairs(positions, pair_radius(gains), sort=False)
    if pairs.shape[0]:
        d = norms(_rows(positions, pairs[:, 0]) - _rows(positions, pairs[:, 1]))
        commu = pairs[d <= gains.d_commu]
    else:
        commu = pairs
    u = formation_terms(positions, velocities, guidance, gains, commu)
    if not gains.saturate_output:
        return u
    if gains.separation_guard:
        active = guidance.alliance >= 0
        g = separation_guard(positions, velocities, gains, pairs, active, present)
        g = saturate(_feasible(g, velocities, v_min, gains.v_max), gains.u_max)
        budget = np.maximum(gains.u_max - norms(g), 0.0)
        u = g + saturate(u, budget)
    else:
        u = saturate(u, gains.u_max)
    u[guidance.alliance < 0] = 0.0
    if obstacles is not None and obstacles.count:
        u, _ = obstacle_terms_reference(
            positions, velocities, u, guidance.alliance >= 0, v_min, obstacles, gains
        )
    return u


def _turning_circle_free(
    q: FloatArray, w: FloatArray, obstacles: ObstacleField, u_max: float
) -> NDArray[np.bool_]:
    """(n,) True where one of the two turning circles (radius |w|^2 / u_max, either side) of
    a vehicle at ``q`` with velocity ``w`` is ``buffer_m`` clear of every keep-out zone."""
    speed = norms(w)
    radius = speed**2 / u_max
    perp = np.stack([-w[:, 1], w[:, 0]], axis=1) / np.maximum(speed, 1e-6)[:, None]
    need = radius + obstacles.buffer_m
    free = np.zeros(q.shape[0], dtype=bool)
    for side in (1.0, -1.0):
        sd, _ = signed_distance(q + side * radius[:, None] * perp, obstacles)
        free |= sd.min(axis=1) >= need
    still = speed < 1e-6
    if np.any(still):
        sd, _ = signed_distance(q[still], obstacles)
        free[still] = sd.min(axis=1) >= obstacles.buffer_m
    return free


def obstacle_terms_reference(
    positions: FloatArray,
    velocities: FloatArray,
    u: FloatArray,
    active: NDArray[np.bool_],
    v_min: ArrayLike,
    obstacles: ObstacleField,
    gains: ControlGains,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The obstacle terms after the law (docs/obstacles.md), for every controlled vehicle of
    any alliance: returns the accelerations (n, 2) and ``guarded`` (n,), True where the
    turning-circle guard overrode them.

    1. Repulsion (Khatib's FIRAS term): ``eta (1/rho - 1/rho_0) / rho^2`` along the outward
       normal of each keep-out zone whose signed distance rho (floored at 1 m) is below
       rho_0 = ``influence_m``; added to ``u`` and saturated to u_max again.
    2. Turning-circle guard (the hard guarantee): the state one period ahead under that
       acceleration (semi-implicit Euler, speed clamped to [v_min, v_max], as the vehicle
       model integrates it) must keep at least one of its two turning circles (radius
       |v|^2 / u_max) ``buffer_m`` clear of every keep-out zone. If not, the vehicle turns at
       u_max now onto a free turning circle of its current state (the one the law leans
       to when both are free; the clearer one if neither is). A vehicle on a free circle can
       fly it for ever, so no vehicle enters a keep-out zone (docs/obstacles.md, the
       guarantee and its conditions).

    Vehicles farther than ``max(rho_0, 2 v_max^2 / u_max + buffer) + 2 v_max dt`` from every
    zone are left as they are (neither term can act on them).
    """
    x = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    n = x.shape[0]
    out = np.array(u, dtype=np.float64, copy=True)
    guarded = np.zeros(n, dtype=bool)
    r_max = gains.v_max**2 / gains.u_max
    reach = max(obstacles.influence_m, 2.0 * r_max + obstacles.buffer_m)
    reach += 2.0 * gains.v_max * obstacles.dt
    sd, normal = signed_distance(x, obstacles)
    near = np.asarray(active, dtype=bool) & (sd.min(axis=1) < reach)
    if not np.any(near):
        return out, guarded
    rows = np.flatnonzero(near)
    a = out[rows]
    if obstacles.repulsion:
        rho = np.maximum(sd[rows], 1.0)
        inside = sd[rows] < obstacles.influence_m
        mag = np.where(
            inside, obstacles.gain * (1.0 / rho - 1.0 / obstacles.influence_m) / rho**2, 0.0
        )
        a = saturate(a + np.einsum("ik,ikd->id", mag, normal[rows]), gains.u_max)
    out[rows] = a
    if not obstacles.guard:
        return out, guarded
    floor = np.broadcast_to(np.asarray(v_min, dtype=np.float64), (n,))[rows]
    w = clamp_speed(v[rows] + a * obstacles.dt, floor, gains.v_max)
    q = x[rows] + w * obstacles.dt
    unsafe = ~_turning_circle_free(q, w, obstacles, gains.u_max)
    if not np.any(unsafe):
        return out, guarded
    rows, a = rows[unsafe], a[unsafe]
    guarded[rows] = True
    vel = v[rows]
    speed = norms(vel)
    perp = np.stack([-vel[:, 1], vel[:, 0]], axis=1) / np.maximum(speed, 1e-12)[:, None]
    radius = speed**2 / gains.u_max
    need = radius + obstacles.buffer_m
    sr = signed_distance(x[rows] + radius[:, None] * perp, obstacles)[0].min(axis=1)
    sl = signed_distance(x[rows] - radius[:, None] * perp, obstacles)[0].min(axis=1)
    lean_right = np.einsum("ij,ij->i", perp, a) >= 0.0
    right = np.where(
        (sr >= need) & (sl >= need),
        lean_right,
        np.where((sr >= need) | (sl >= need), sr >= need, sr >= sl),
    )
    # A turn that keeps the speed: a pure sideways u_max raises it by (u_max dt)^2 / 2V a
    # period, which over a whole circle (~470 periods) widens it by metres of the buffer.
    brake = np.minimum(1.0, gains.u_max * obstacles.dt / (2.0 * np.maximum(speed, 1e-12)))
    side = np.where(right, 1.0, -1.0) * np.sqrt(1.0 - brake**2)
    tangent = vel / np.maximum(speed, 1e-12)[:, None]
    turn = gains.u_max * (side[:, None] * perp - brake[:, None] * tangent)
    still = speed < 1e-6
    if np.any(still):
        k = np.argmin(sd[rows[still]], axis=1)
        turn[still] = gains.u_max * normal[rows[still], k]
    out[rows] = turn
    return out, guarded


def setpoints(
    velocities: FloatArray, accel: FloatArray, dt: float, v_min: ArrayLike, v_max: float
) -> FloatArray:
    """Velocity setpoints v_i + u_i dt clamped to [v_min, v_max] (docs/algorithm.md §8), (n, 2)."""
    return clamp_speed(velocities + accel * dt, v_min, v_max, heading_hint=velocities)
