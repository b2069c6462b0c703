"""Geofence geometry and the in-flight setpoint clip (issue 5, item 3). Pure numpy.

The fence is an inclusion polygon ``(m, 2)`` of ``[north, east]`` vertices in metres in the
mission frame (docs/algorithm.md §2), in either winding, not closed (the last vertex joins the
first). Positions and velocities are ``(n, 2)`` (``(n_vehicles, dim)``, NED, SI units).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_EPS = 1e-9


def _poly(fence: ArrayLike) -> tuple[FloatArray, FloatArray]:
    a = np.asarray(fence, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 3:
        raise ValueError(f"fence must be (m >= 3, 2) vertices, got shape {a.shape}")
    return a, np.roll(a, -1, axis=0)


def signed_area(fence: ArrayLike) -> float:
    """Shoelace area in m^2 (positive: counter-clockwise in the (north, east) plane)."""
    a, b = _poly(fence)
    return 0.5 * float(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]))


def inside(points: ArrayLike, fence: ArrayLike) -> BoolArray:
    """``(n,)`` True for points strictly inside the polygon (ray casting; edges count as in)."""
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    a, b = _poly(fence)
    px, py = p[:, 0:1], p[:, 1:2]
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    straddle = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = (bx - ax) * (py - ay) / (by - ay) + ax
    crossings = np.sum(straddle & (px < x_cross), axis=1)
    return np.asarray(crossings % 2 == 1) | (distance_to_boundary(p, fence) < 1e-6)


def _segment_distances(
    p: FloatArray, a: FloatArray, b: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Distances ``(n, m)`` from points to edges and the edge parameter of the nearest point."""
    d = b - a
    length2 = np.maximum(np.sum(d * d, axis=1), _EPS)
    t = np.clip(((p[:, None, :] - a[None]) * d[None]).sum(axis=2) / length2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * d[None]
    return np.linalg.norm(p[:, None, :] - nearest, axis=2), t


def distance_to_boundary(points: ArrayLike, fence: ArrayLike) -> FloatArray:
    """``(n,)`` distance in metres from each point to the nearest edge."""
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    a, b = _poly(fence)
    dist, _ = _segment_distances(p, a, b)
    return np.asarray(dist.min(axis=1))


def _orient(o: FloatArray, u: FloatArray, w: FloatArray) -> FloatArray:
    return np.asarray(
        (u[..., 0] - o[..., 0]) * (w[..., 1] - o[..., 1])
        - (u[..., 1] - o[..., 1]) * (w[..., 0] - o[..., 0])
    )


def _crossings(p: FloatArray, q: FloatArray, a: FloatArray, b: FloatArray) -> BoolArray:
    """``(n, m)`` True where segment p_i -> q_i properly crosses segment a_j -> b_j."""
    P, Q, A, B = p[:, None, :], q[:, None, :], a[None], b[None]
    d1, d2 = _orient(A, B, P), _orient(A, B, Q)
    d3, d4 = _orient(P, Q, A), _orient(P, Q, B)
    return np.asarray((d1 * d2 < 0) & (d3 * d4 < 0))


def crosses_boundary(start: ArrayLike, end: ArrayLike, fence: ArrayLike) -> BoolArray:
    """``(n,)`` True where the segment start -> end properly crosses an edge of the fence."""
    p = np.atleast_2d(np.asarray(start, dtype=np.float64))
    q = np.atleast_2d(np.asarray(end, dtype=np.float64))
    a, b = _poly(fence)
    return np.asarray(_crossings(p, q, a, b).any(axis=1))


def self_intersections(fence: ArrayLike) -> list[tuple[int, int]]:
    """Pairs of edges (i, j), i < j, that cross: a simple polygon has none."""
    a, b = _poly(fence)
    cross = _crossings(a, b, a, b)
    return [(int(i), int(j)) for i, j in zip(*np.nonzero(np.triu(cross, 1)), strict=True)]


def segment_inside(start: ArrayLike, end: ArrayLike, fence: ArrayLike) -> BoolArray:
    """``(n,)`` True where the whole straight leg start -> end stays inside the fence."""
    return np.asarray(
        inside(start, fence) & inside(end, fence) & ~crosses_boundary(start, end, fence)
    )


def circle_inside(centre: ArrayLike, radius: float, fence: ArrayLike) -> bool:
    """Is the circle of ``radius`` metres about ``centre`` (2,) inside the fence?"""
    c = np.asarray(centre, dtype=np.float64).reshape(1, 2)
    return bool(inside(c, fence)[0] and distance_to_boundary(c, fence)[0] >= radius)


def clip_setpoint_to_fence(
    position: ArrayLike,
    velocity_setpoint: ArrayLike,
    fence: ArrayLike,
    dt: float,
    margin_m: float = 0.0,
) -> tuple[FloatArray, BoolArray]:
    """Clip velocity setpoints that would take vehicles out of the fence within ``dt``.

    ``position`` ``(n, 2)`` m and ``velocity_setpoint`` ``(n, 2)`` m/s in the mission frame,
    ``fence`` ``(m, 2)`` the inclusion polygon, ``dt`` s the look-ahead (the control period),
    ``margin_m`` a distance to keep from the boundary. Returns the velocities ``(n, 2)`` to
    send and ``clipped`` ``(n,)`` True where a setpoint was changed.

    Rule, per vehicle, with ``p' = p + v dt``: a setpoint whose ``p'`` is inside, at least
    ``margin_m`` from the boundary and reached without crossing an edge is kept. Otherwise,
    inside the fence, the velocity's outward component across the nearest edge of ``p'`` is
    removed (the vehicle slides along the fence), and if that still leaves, the setpoint is
    zero; outside the fence (already breached), the velocity points to the nearest boundary
    point at the setpoint's speed, back in.
    """
    p = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    v = np.array(velocity_setpoint, dtype=np.float64).reshape(-1, 2)
    if p.shape != v.shape:
        raise ValueError(f"position {p.shape} and velocity {v.shape} must both be (n, 2)")
    a, b = _poly(fence)
    ccw = signed_area(fence) > 0
    pred = p + v * dt
    keep = (
        inside(pred, fence)
        & (distance_to_boundary(pred, fence) >= margin_m)
        & ~crosses_boundary(p, pred, fence)
    )
    out = v.copy()
    now_inside = inside(p, fence)
    d_pred, _ = _segment_distances(pred, a, b)
    nearest_edge = np.argmin(d_pred, axis=1)
    d_now, t_now = _segment_distances(p, a, b)
    for i in np.flatnonzero(~keep):
        speed = float(np.hypot(*v[i]))
        if not now_inside[i]:
            k = int(np.argmin(d_now[i]))
            target = a[k] + t_now[i, k] * (b[k] - a[k])
            towards = target - p[i]
            norm = float(np.hypot(*towards))
            out[i] = towards / norm * speed if norm > _EPS else 0.0
            continue
        k = int(nearest_edge[i])
        edge = b[k] - a[k]
        outward = np.array([edge[1], -edge[0]]) if ccw else np.array([-edge[1], edge[0]])
        outward /= max(float(np.hypot(*outward)), _EPS)
        vn = float(out[i] @ outward)
        if vn > 0:
            out[i] = out[i] - vn * outward
        slid = p[i : i + 1] + out[i : i + 1] * dt
        if not (segment_inside(p[i : i + 1], slid, fence)[0]):
            out[i] = 0.0
    clipped = np.any(np.abs(out - v) > 1e-9, axis=1)
    return out, np.asarray(clipped)
