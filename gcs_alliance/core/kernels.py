"""Compiled per-pair loops of the control law and the per-step metrics (numba).

Numpy pays ~1-5 us per call whatever the array size, and one control step of the law of
docs/algorithm.md §8 written as array operations is ~100 calls over the neighbour pairs (the
distances, then the formation terms, then the guard, each over freshly gathered rows). These kernels
make one pass over the pairs instead, computing each pair's difference and distance once for the
formation terms (docs/algorithm.md §8, eq. 16-20) and for the separation guard, then one pass over
the vehicles. The numpy version in :mod:`gcs_alliance.core.control` stays as the readable statement
of the law and the tests check the kernels against it.

The kernels are compiled on first use and cached next to this file (``cache=True``), so only
the first run of a fresh checkout pays the compilation (a few seconds). They are internal:
callers use :func:`gcs_alliance.core.control.accelerations` and the metrics of
:mod:`gcs_alliance.core.tick`. Array arguments must be C-contiguous float64 / intp. The pass
of the no-fly zones is in :mod:`gcs_alliance.core.obstacle_kernels`; :func:`warm_up` loads
both.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gcs_alliance.core.jit import SAT_TINY as _SAT_TINY
from gcs_alliance.core.jit import TINY as _TINY
from gcs_alliance.core.jit import jit as _jit
from gcs_alliance.core.obstacle_kernels import obstacle_step


@_jit
def _bump(d: float, d_expect: float, h: float) -> float:
    """a_ij = f(d / d_expect) of docs/algorithm.md §8 (graph.adjacency_weight, one value)."""
    xi = d / d_expect
    if 0.0 <= xi < h:
        return 1.0
    if h <= xi <= 1.0:
        return 0.5 * (1.0 + math.cos(math.pi * (xi - h) / (1.0 - h)))
    return 0.0


@_jit
def _nan_to_num(x: float) -> float:
    if math.isnan(x):
        return 0.0
    if math.isinf(x):
        return 1.7976931348623157e308 if x > 0 else -1.7976931348623157e308
    return x


@_jit
def control_step(
    x: Any,  # (n, 2) positions
    v: Any,  # (n, 2) velocities
    alliance: Any,  # (n,) intp, -1 uncontrolled
    leader: Any,  # (n,) intp
    offsets: Any,  # (n, 2)
    nav: Any,  # (n, 2) leaders' navigation velocity
    v_min: Any,  # (n,) speed floor
    pairs: Any,  # (P, 2) intp, any radius >= d_commu
    here: Any,  # (n,) bool: flown, or not flown with a current position (the guard's)
    d_expect: float,
    d_commu: float,
    h: float,
    lambda_1: float,
    lambda_2: float,
    b_repulsion: float,
    k_v: float,
    k_0: float,
    u_max: float,
    v_max: float,
    d_wing: float,
    d_safe: float,
    nav_gain: float,
    neighbour_consensus: bool,
    guard_on: bool,
    saturate_output: bool,
    guard_dodge: bool,
) -> Any:
    """The accelerations of :func:`gcs_alliance.core.control.accelerations`, (n, 2)."""
    n = x.shape[0]
    u = np.zeros((n, 2))
    g = np.zeros((n, 2))
    horizon = v_max / u_max
    d_floor = 0.5 * d_wing
    inv_de = 1.0 / d_expect
    guard = guard_on and saturate_output
    for p in range(pairs.shape[0]):
        i = pairs[p, 0]
        j = pairs[p, 1]
        dx0 = x[i, 0] - x[j, 0]
        dx1 = x[i, 1] - x[j, 1]
        ai = alliance[i]
        if ai >= 0 and ai == alliance[j]:
            dist = math.sqrt(dx0 * dx0 + dx1 * dx1)
            if dist <= d_commu:
                # Eq. (20) position coordination and eq. (16)-(17) repulsion (control.py).
                a = _bump(dist, d_expect, h)
                push = 0.0
                if dist < d_expect:
                    dc = max(dist, d_floor)
                    push = lambda_2 * b_repulsion * (1.0 / dc - inv_de) / (dc * dc)
                    push /= max(dist, _TINY)
                c = push - lambda_1 * a
                la = lambda_1 * a
                t0 = c * dx0 + la * (offsets[i, 0] - offsets[j, 0])
                t1 = c * dx1 + la * (offsets[i, 1] - offsets[j, 1])
                if neighbour_consensus:
                    t0 -= k_v * a * (v[i, 0] - v[j, 0])
                    t1 -= k_v * a * (v[i, 1] - v[j, 1])
                u[i, 0] += t0
                u[i, 1] += t1
                u[j, 0] -= t0
                u[j, 1] -= t1
        if guard and here[i] and here[j] and (alliance[i] >= 0 or alliance[j] >= 0):
            # Separation guard (control.separation_guard): closest approach over the horizon;
            # a flown vehicle and one not flown: the flown one pushed twice (the other's push
            # is not used: its row is zeroed below).
            r0 = -dx0
            r1 = -dx1
            w0 = v[j, 0] - v[i, 0]
            w1 = v[j, 1] - v[i, 1]
            ww = w0 * w0 + w1 * w1
            rw = r0 * w0 + r1 * w1
            t_ca = -rw / max(ww, _TINY) if ww > _TINY else 0.0
            t_ca = min(max(t_ca, 0.0), horizon)
            c0 = r0 + w0 * t_ca
            c1 = r1 + w1 * t_ca
            d_ca = math.sqrt(c0 * c0 + c1 * c1)
            threat = min(max(2.0 * (d_safe - d_ca) / (d_safe - d_wing), 0.0), 1.0)
            if threat <= 0.0:
                continue
            rr = r0 * r0 + r1 * r1
            if rr <= d_safe * d_safe:
                t_enter = 0.0
            else:
                disc = max(rw * rw - ww * (rr - d_safe * d_safe), 0.0)
                t_enter = (-rw - math.sqrt(disc)) / max(ww, _TINY)
            t_enter = min(max(min(t_enter, t_ca), 0.0), horizon)
            q = t_enter / horizon
            mag = u_max * threat * (1.0 - q * q)
            if mag <= 0.0:
                continue
            if alliance[i] < 0 or alliance[j] < 0:
                mag *= 2.0
            if d_ca > 1e-3:
                e0 = c0 / d_ca
                e1 = c1 / d_ca
            else:
                # dead-on collision course: sideways, perpendicular to the relative velocity
                # (the escape from the head-on saddle); without the dodge, along the line of
                # centres, as a plain repulsion pushes (control.separation_guard)
                e0 = -w1 if guard_dodge else r0
                e1 = w0 if guard_dodge else r1
                pn = math.sqrt(e0 * e0 + e1 * e1)
                if pn < _TINY:
                    e0 = 1.0
                    e1 = 0.0
                    pn = 1.0
                e0 /= pn
                e1 /= pn
            g[i, 0] -= e0 * mag
            g[i, 1] -= e1 * mag
            g[j, 0] += e0 * mag
            g[j, 1] += e1 * mag
    for i in range(n):
        if alliance[i] < 0:
            u[i, 0] = 0.0
            u[i, 1] = 0.0
            continue
        lead = leader[i] if leader[i] >= 0 else i  # no leader: the leader terms vanish
        if leader[i] == i:
            # Leaders navigate: a saturated velocity-tracking term, no consensus.
            n0 = nav_gain * _nan_to_num(nav[i, 0] - v[i, 0])
            n1 = nav_gain * _nan_to_num(nav[i, 1] - v[i, 1])
            s = min(1.0, u_max / max(math.sqrt(n0 * n0 + n1 * n1), _SAT_TINY))
            u[i, 0] = n0 * s
            u[i, 1] = n1 * s
        else:
            if not neighbour_consensus:
                u[i, 0] -= k_v * (v[i, 0] - v[lead, 0])
                u[i, 1] -= k_v * (v[i, 1] - v[lead, 1])
            # Pinning to the leader: -k_0 (x_i - x_L - (p_i - p_L)).
            u[i, 0] -= k_0 * (x[i, 0] - x[lead, 0] - (offsets[i, 0] - offsets[lead, 0]))
            u[i, 1] -= k_0 * (x[i, 1] - x[lead, 1] - (offsets[i, 1] - offsets[lead, 1]))
        if not saturate_output:
            continue
        f0 = u[i, 0]
        f1 = u[i, 1]
        if guard:
            g0, g1 = _feasible(g[i, 0], g[i, 1], v[i, 0], v[i, 1], v_min[i], v_max)
            gn = math.sqrt(g0 * g0 + g1 * g1)
            s = min(1.0, u_max / max(gn, _SAT_TINY))
            g0 *= s
            g1 *= s
            budget = max(u_max - math.sqrt(g0 * g0 + g1 * g1), 0.0)
        else:
            g0 = 0.0
            g1 = 0.0
            budget = u_max
        s = min(1.0, budget / max(math.sqrt(f0 * f0 + f1 * f1), _SAT_TINY))
        u[i, 0] = g0 + f0 * s
        u[i, 1] = g1 + f1 * s
    return u


@_jit
def _feasible(
    a0: float, a1: float, v0: float, v1: float, v_min: float, v_max: float
) -> tuple[float, float]:
    """control._feasible for one vehicle: at a speed limit, turn instead of braking/speeding."""
    speed = math.sqrt(v0 * v0 + v1 * v1)
    if speed <= _TINY:
        return a0, a1
    e0 = v0 / speed
    e1 = v1 / speed
    along = a0 * e0 + a1 * e1
    blocked = (speed <= v_min * 1.01 and along < 0.0) or (speed >= v_max * 0.99 and along > 0.0)
    if not blocked:
        return a0, a1
    c0 = a0 - along * e0
    c1 = a1 - along * e1
    cn = math.sqrt(c0 * c0 + c1 * c1)
    mag = math.sqrt(a0 * a0 + a1 * a1)
    if cn > 1e-6 * max(mag, _TINY):
        return c0 / cn * mag, c1 / cn * mag
    return -e1 * mag, e0 * mag  # head-on along the track: turn right (a fixed convention)


@_jit
def _find(parent: Any, a: int) -> int:
    root = a
    while parent[root] != root:
        root = parent[root]
    while parent[a] != root:  # path compression
        nxt = parent[a]
        parent[a] = root
        a = nxt
    return root


@_jit
def step_metrics(
    x: Any,  # (n, 2) positions
    group: Any,  # (n,) intp alliance of each live controlled vehicle, -1 otherwise
    leader: Any,  # (n,) intp leader index, -1 for none
    offsets: Any,  # (n, 2)
    alive: Any,  # (n,) bool: live vehicles, for the minimum separation
    pairs: Any,  # (P, 2) intp neighbour pairs within some radius >= d_commu
    d_commu: float,
    n_groups: int,
) -> tuple[int, float, float]:
    """(communications count, worst alliance's mean pair formation error, minimum separation
    over the live vehicles among ``pairs``, inf if none): what
    :func:`gcs_alliance.core.tick.tick_metrics` records each step (docs/algorithm.md §4 and §9),
    with the semantics of :func:`gcs_alliance.core.metrics.communications_count`,
    :func:`~gcs_alliance.core.metrics.mean_pair_formation_error` and ``min_separation``."""
    n = x.shape[0]
    parent = np.arange(n)
    degree = np.zeros(n, dtype=np.intp)
    min_sep = np.inf
    for p in range(pairs.shape[0]):
        i = pairs[p, 0]
        j = pairs[p, 1]
        d0 = x[i, 0] - x[j, 0]
        d1 = x[i, 1] - x[j, 1]
        dd = d0 * d0 + d1 * d1
        if alive[i] and alive[j]:
            min_sep = min(min_sep, dd)
        if group[i] >= 0 and group[i] == group[j] and dd <= d_commu * d_commu:
            degree[i] += 1
            degree[j] += 1
            ri = _find(parent, i)
            rj = _find(parent, j)
            if ri != rj:
                parent[max(ri, rj)] = min(ri, rj)
    led = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if group[i] >= 0 and leader[i] == i:
            led[_find(parent, i)] = True
    comms = 0
    for i in range(n):
        if group[i] >= 0 and led[_find(parent, i)]:
            if leader[i] != i:
                comms += 1  # a follower the leader reaches: one guided message
        else:
            comms += degree[i]  # not reached: hears each neighbour of its alliance
    # Formation error: per alliance, the mean over member pairs of |(x_i - x_j) - (p_i - p_j)|.
    order = np.argsort(group, kind="stable")
    worst = 0.0
    start = 0
    while start < n:
        k = group[order[start]]
        stop = start
        while stop < n and group[order[stop]] == k:
            stop += 1
        m = stop - start
        if k >= 0 and k < n_groups and m >= 2:
            total = 0.0
            for a in range(start, stop):
                ia = order[a]
                e0 = x[ia, 0] - offsets[ia, 0]
                e1 = x[ia, 1] - offsets[ia, 1]
                for b in range(a + 1, stop):
                    ib = order[b]
                    f0 = e0 - (x[ib, 0] - offsets[ib, 0])
                    f1 = e1 - (x[ib, 1] - offsets[ib, 1])
                    total += math.sqrt(f0 * f0 + f1 * f1)
            worst = max(worst, 2.0 * total / (m * (m - 1)))
        start = stop
    return comms, worst, math.sqrt(min_sep)


def warm_up() -> None:
    """Load (or, on a fresh checkout, compile) every kernel now, so that the first control
    tick does not pay for it: the ground station calls this before preflight and ``simulate``
    before its clock starts."""
    x = np.zeros((2, 2))
    x[1, 0] = 100.0
    ids = np.zeros(2, dtype=np.intp)
    pairs = np.array([[0, 1]], dtype=np.intp)
    control_step(
        x, x, ids, ids, x, x, np.zeros(2), pairs, np.ones(2, dtype=np.bool_),
        290.0, 348.0, 0.2, 0.5, 5.0, 4.0, 1.0, 0.1, 1.5, 16.7, 6.0, 18.0, 0.5, False, True, True,
        True,
    )  # fmt: skip
    step_metrics(x, ids, ids, x, np.ones(2, dtype=np.bool_), pairs, 348.0, 1)
    # The obstacle pass too: compiling it at the first tick of a mission with no-fly zones
    # stalls the loop for seconds of wall time, which a swarm at 20x reads as a lost link.
    x[0, 0] = 150.0
    v = np.ones((2, 2))
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    obstacle_step(
        x, v, x, np.ones(2, dtype=np.bool_), np.zeros(2), np.array([[120.0, 0.0, 5.0]]),
        square, np.array([0, 4], dtype=np.intp), np.zeros(1), np.array([[5.0, 5.0, 8.0]]),
        150.0, 1.4e5, 10.0, 1.5, 16.7, 0.1, True, True,
    )  # fmt: skip
