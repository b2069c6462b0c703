"""The compiled pass of the no-fly zones (docs/obstacles.md, numba): each controlled
vehicle's repulsion from the keep-out zones near it, then the turning-circle guard.

:func:`obstacle_step` is the statement of :func:`gcs_alliance.core.control
.obstacle_terms_reference` in one pass over the vehicles; the tests hold it to that numpy
version. Internal: callers use :func:`gcs_alliance.core.control.accelerations` with an
obstacle field; :func:`gcs_alliance.core.kernels.warm_up` compiles it. Array arguments must
be C-contiguous float64 / intp / bool.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gcs_alliance.core.jit import SAT_TINY as _SAT_TINY
from gcs_alliance.core.jit import TINY as _TINY
from gcs_alliance.core.jit import jit as _jit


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
def _sd_circle(px: float, py: float, circles: Any, k: int) -> tuple[float, float, float]:
    """Signed distance of (px, py) to keep-out circle k and the outward unit normal ((1, 0)
    at the centre)."""
    r0 = px - circles[k, 0]
    r1 = py - circles[k, 1]
    d = math.sqrt(r0 * r0 + r1 * r1)
    if d > _TINY:
        return d - circles[k, 2], r0 / d, r1 / d
    return d - circles[k, 2], 1.0, 0.0


@_jit
def _bound_gap(px: float, py: float, bounds: Any, margins: Any, k: int) -> float:
    """No more than the signed distance of (px, py) to keep-out polygon k: the distance to its
    bounding circle grown by the margin (the cheap test before ``_sd_polygon``)."""
    b0 = px - bounds[k, 0]
    b1 = py - bounds[k, 1]
    gap: float = math.sqrt(b0 * b0 + b1 * b1) - bounds[k, 2] - margins[k]
    return gap


@_jit
def _firas(sd: float, gain: float, influence: float) -> float:
    """The magnitude of Khatib's FIRAS repulsion at signed distance ``sd`` (floored at 1 m)
    from a zone within ``influence``."""
    rho = max(sd, 1.0)
    return gain * (1.0 / rho - 1.0 / influence) / (rho * rho)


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
        sd, m0, m1 = _sd_circle(px, py, circles, cc[c])
        if sd < best:
            best = sd
            n0 = m0
            n1 = m1
    for c in range(np_):
        k = pc[c]
        if _bound_gap(px, py, bounds, margins, k) >= best:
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
            if _bound_gap(px, py, bounds, margins, k) < reach:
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
                sd, m0, m1 = _sd_circle(px, py, circles, cc[c])
                if sd < influence:
                    mag = _firas(sd, gain, influence)
                    f0 += mag * m0
                    f1 += mag * m1
            for c in range(np_):
                k = pc[c]
                if _bound_gap(px, py, bounds, margins, k) >= influence:
                    continue
                sd, m0, m1 = _sd_polygon(px, py, verts, starts[k], starts[k + 1], margins[k])
                if sd < influence:
                    mag = _firas(sd, gain, influence)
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
