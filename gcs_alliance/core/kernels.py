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
:mod:`gcs_alliance.core.tick`. Array arguments must be C-contiguous float64 / intp.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np

_TINY = 1e-9
_SAT_TINY = 1e-12  # dynamics.saturate's floor on the norm

_F = TypeVar("_F", bound=Callable[..., Any])


def _jit(fn: _F) -> _F:
    """numba.njit, cached on disk, typed for mypy as the function it compiles."""
    return cast(_F, numba.njit(cache=True, nogil=True)(fn))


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
        if guard and alliance[i] >= 0 and alliance[j] >= 0:
            # Separation guard (control.separation_guard): closest approach over the horizon.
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
            if d_ca > 1e-3:
                e0 = c0 / d_ca
                e1 = c1 / d_ca
            else:  # dead-on collision course: sideways, perpendicular to the relative velocity
                e0 = -w1
                e1 = w0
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
        x, x, ids, ids, x, x, np.zeros(2), pairs,
        290.0, 348.0, 0.2, 0.5, 5.0, 4.0, 1.0, 0.1, 1.5, 16.7, 6.0, 18.0, 0.5, False, True, True,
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


# --- obstacles (docs/obstacles.md) ---------------------------------------------------------


@_jit
def _sd_polygon(
    px: float, py: float, verts: Any, a0: int, a1: int, margin: float
) -> tuple[float, float, float]:
    """Signed distance of (px, py) to polygon verts[a0:a1] grown by ``margin``, and the
    outward unit normal (obstacles.signed_distance for one point and one polygon)."""
    best = np.inf
    qx = 0.0
    qy = 0.0
    crossings = 0
    m = a1 - a0
    for e in range(m):
        ax = verts[a0 + e, 0]
        ay = verts[a0 + e, 1]
        nxt = a0 + (e + 1) % m
        bx = verts[nxt, 0]
        by = verts[nxt, 1]
        dx = bx - ax
        dy = by - ay
        length2 = max(dx * dx + dy * dy, _TINY)
        t = min(max(((px - ax) * dx + (py - ay) * dy) / length2, 0.0), 1.0)
        nx = ax + t * dx
        ny = ay + t * dy
        d = math.sqrt((px - nx) * (px - nx) + (py - ny) * (py - ny))
        if d < best:
            best = d
            qx = nx
            qy = ny
        if (ay > py) != (by > py) and px < dx * (py - ay) / dy + ax:
            crossings += 1
    sign = -1.0 if crossings % 2 == 1 else 1.0
    if best > _TINY:
        return sign * best - margin, sign * (px - qx) / best, sign * (py - qy) / best
    return -margin, 1.0, 0.0


@_jit
def _nearest_obstacle(
    px: float, py: float, circles: Any, verts: Any, starts: Any, margins: Any, bounds: Any,
    cap: float, cc: Any, nc: int, pc: Any, np_: int,
) -> tuple[float, float, float]:  # fmt: skip
    """The smallest keep-out signed distance at (px, py) and its outward normal, over the
    circles ``cc[:nc]`` and polygons ``pc[:np_]`` (indices, in file order); obstacles farther
    than ``cap`` (by their bounding circle) are skipped (the result is then >= cap)."""
    best = cap
    n0 = 1.0
    n1 = 0.0
    for c in range(nc):
        k = cc[c]
        r0 = px - circles[k, 0]
        r1 = py - circles[k, 1]
        d = math.sqrt(r0 * r0 + r1 * r1)
        sd = d - circles[k, 2]
        if sd < best:
            best = sd
            if d > _TINY:
                n0 = r0 / d
                n1 = r1 / d
            else:
                n0 = 1.0
                n1 = 0.0
    for c in range(np_):
        k = pc[c]
        b0 = px - bounds[k, 0]
        b1 = py - bounds[k, 1]
        if math.sqrt(b0 * b0 + b1 * b1) - bounds[k, 2] - margins[k] >= best:
            continue
        sd, m0, m1 = _sd_polygon(px, py, verts, starts[k], starts[k + 1], margins[k])
        if sd < best:
            best = sd
            n0 = m0
            n1 = m1
    return best, n0, n1


@_jit
def obstacle_step(
    x: Any,  # (n, 2) positions
    v: Any,  # (n, 2) velocities
    u: Any,  # (n, 2) the control law's accelerations, saturated
    active: Any,  # (n,) bool: controlled vehicles
    v_min: Any,  # (n,) speed floor
    circles: Any,  # (C, 3) north, east, keep-out radius
    verts: Any,  # (V, 2)
    starts: Any,  # (P + 1,) intp
    margins: Any,  # (P,)
    bounds: Any,  # (P, 3)
    influence: float,
    gain: float,
    buffer: float,
    u_max: float,
    v_max: float,
    dt: float,
    repulsion: bool,
    guard: bool,
) -> tuple[Any, Any]:
    """control.obstacle_terms_reference in one pass over the vehicles: (accelerations (n, 2),
    guarded (n,) bool: the turning-circle guard overrode the law)."""
    n = x.shape[0]
    out = u.copy()
    guarded = np.zeros(n, dtype=np.bool_)
    r_max = v_max * v_max / u_max
    reach = max(influence, 2.0 * r_max + buffer) + 2.0 * v_max * dt
    # Per vehicle, the zones within ``reach`` by their bounding circle: the only ones that
    # can act on it, or on its turning circles (centres within v_max^2 / u_max + v_max dt).
    cc = np.empty(circles.shape[0], dtype=np.intp)
    pc = np.empty(bounds.shape[0], dtype=np.intp)
    for i in range(n):
        if not active[i]:
            continue
        px = x[i, 0]
        py = x[i, 1]
        nc = 0
        for k in range(circles.shape[0]):
            r0 = px - circles[k, 0]
            r1 = py - circles[k, 1]
            if math.sqrt(r0 * r0 + r1 * r1) - circles[k, 2] < reach:
                cc[nc] = k
                nc += 1
        np_ = 0
        for k in range(bounds.shape[0]):
            b0 = px - bounds[k, 0]
            b1 = py - bounds[k, 1]
            if math.sqrt(b0 * b0 + b1 * b1) - bounds[k, 2] - margins[k] < reach:
                pc[np_] = k
                np_ += 1
        if nc + np_ == 0:
            continue
        near, _, _ = _nearest_obstacle(
            px, py, circles, verts, starts, margins, bounds, reach, cc, nc, pc, np_
        )
        if near >= reach:
            continue
        a0 = u[i, 0]
        a1 = u[i, 1]
        if repulsion:
            # FIRAS (Khatib 1986) over every keep-out zone within rho_0 = influence.
            f0 = 0.0
            f1 = 0.0
            for c in range(nc):
                k = cc[c]
                r0 = px - circles[k, 0]
                r1 = py - circles[k, 1]
                d = math.sqrt(r0 * r0 + r1 * r1)
                sd = d - circles[k, 2]
                if sd < influence:
                    rho = max(sd, 1.0)
                    mag = gain * (1.0 / rho - 1.0 / influence) / (rho * rho)
                    if d > _TINY:
                        f0 += mag * r0 / d
                        f1 += mag * r1 / d
                    else:
                        f0 += mag
            for c in range(np_):
                k = pc[c]
                b0 = px - bounds[k, 0]
                b1 = py - bounds[k, 1]
                if math.sqrt(b0 * b0 + b1 * b1) - bounds[k, 2] - margins[k] >= influence:
                    continue
                sd, m0, m1 = _sd_polygon(px, py, verts, starts[k], starts[k + 1], margins[k])
                if sd < influence:
                    rho = max(sd, 1.0)
                    mag = gain * (1.0 / rho - 1.0 / influence) / (rho * rho)
                    f0 += mag * m0
                    f1 += mag * m1
            a0 += f0
            a1 += f1
            s = min(1.0, u_max / max(math.sqrt(a0 * a0 + a1 * a1), _SAT_TINY))
            a0 *= s
            a1 *= s
        out[i, 0] = a0
        out[i, 1] = a1
        if not guard:
            continue
        # The state one period ahead under (a0, a1), as step_point_mass integrates it.
        w0 = v[i, 0] + a0 * dt
        w1 = v[i, 1] + a1 * dt
        ws = math.sqrt(w0 * w0 + w1 * w1)
        target = min(max(ws, v_min[i]), v_max)
        if ws > 1e-12:
            w0 *= target / ws
            w1 *= target / ws
            ws = target
        q0 = px + w0 * dt
        q1 = py + w1 * dt
        if _has_free_circle(
            q0, q1, w0, w1, ws, u_max, buffer, circles, verts, starts, margins, bounds,
            cc, nc, pc, np_,
        ):  # fmt: skip
            continue
        # Neither turning circle stays free: turn now, at u_max, onto a free circle of the
        # current state (there is one: the previous step's check kept it free).
        speed = math.sqrt(v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1])
        guarded[i] = True
        if speed < 1e-6:
            _, e0, e1 = _nearest_obstacle(
                px, py, circles, verts, starts, margins, bounds, np.inf, cc, nc, pc, np_
            )
            out[i, 0] = u_max * e0
            out[i, 1] = u_max * e1
            continue
        radius = speed * speed / u_max
        p0 = -v[i, 1] / speed  # the right-hand perpendicular (north -> east)
        p1 = v[i, 0] / speed
        cr0 = px + radius * p0
        cr1 = py + radius * p1
        cl0 = px - radius * p0
        cl1 = py - radius * p1
        sr, _, _ = _nearest_obstacle(
            cr0, cr1, circles, verts, starts, margins, bounds, np.inf, cc, nc, pc, np_
        )
        sl, _, _ = _nearest_obstacle(
            cl0, cl1, circles, verts, starts, margins, bounds, np.inf, cc, nc, pc, np_
        )
        need = radius + buffer
        lean_right = p0 * a0 + p1 * a1 >= 0.0
        if sr >= need and sl >= need:
            right = lean_right
        elif sr >= need or sl >= need:
            right = sr >= need
        else:
            right = sr >= sl
        # A turn that keeps the speed (control.obstacle_terms_reference says why).
        brake = min(1.0, u_max * dt / (2.0 * max(speed, 1e-12)))
        sign = (1.0 if right else -1.0) * math.sqrt(1.0 - brake * brake)
        t0 = v[i, 0] / max(speed, 1e-12)
        t1 = v[i, 1] / max(speed, 1e-12)
        out[i, 0] = u_max * (sign * p0 - brake * t0)
        out[i, 1] = u_max * (sign * p1 - brake * t1)
    return out, guarded


@_jit
def _has_free_circle(
    q0: float, q1: float, w0: float, w1: float, ws: float, u_max: float, buffer: float,
    circles: Any, verts: Any, starts: Any, margins: Any, bounds: Any,
    cc: Any, nc: int, pc: Any, np_: int,
) -> bool:  # fmt: skip
    """Is one of the two turning circles (radius ws^2 / u_max) of a vehicle at (q0, q1) with
    velocity (w0, w1) at least ``buffer`` clear of every keep-out zone?"""
    if ws < 1e-6:
        sd, _, _ = _nearest_obstacle(
            q0, q1, circles, verts, starts, margins, bounds, buffer, cc, nc, pc, np_
        )
        return sd >= buffer
    radius = ws * ws / u_max
    p0 = -w1 / ws
    p1 = w0 / ws
    need = radius + buffer
    sd, _, _ = _nearest_obstacle(
        q0 + radius * p0, q1 + radius * p1, circles, verts, starts, margins, bounds, need,
        cc, nc, pc, np_,
    )  # fmt: skip
    if sd >= need:
        return True
    sd, _, _ = _nearest_obstacle(
        q0 - radius * p0, q1 - radius * p1, circles, verts, starts, margins, bounds, need,
        cc, nc, pc, np_,
    )  # fmt: skip
    return sd >= need
