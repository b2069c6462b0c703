"""No-fly zones (static obstacles): geometry, and the sub-goal planner of the escape from the
potential field's local minima (docs/obstacles.md). Pure numpy, no I/O.

An obstacle is a circle or a simple polygon in the mission frame (``[north, east]`` metres),
with a margin; the **keep-out zone** is the obstacle grown by its margin, and no vehicle may
enter it. :class:`ObstacleField` holds every obstacle as flat arrays (the shape the compiled
control pass of :mod:`gcs_alliance.core.kernels` reads) and the parameters of the obstacle
terms of the control law (:func:`gcs_alliance.core.control.obstacle_terms_reference`).

The signed distance of a point to a keep-out zone is its distance to the obstacle's boundary,
negative inside the obstacle, minus the margin: > 0 outside the keep-out zone, <= 0 inside.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_TINY = 1e-9


@dataclass(frozen=True)
class ObstacleField:
    """The mission's no-fly zones and how the control law treats them.

    ``circles`` (C, 3): north, east, keep-out radius (the obstacle's radius plus its margin).
    ``vertices`` (V, 2): every polygon's vertices, one polygon after the other; polygon k is
    ``vertices[starts[k]:starts[k + 1]]`` (``starts`` (P + 1,)), with margin ``margins[k]``
    and bounding circle ``bounds[k]`` (north, east, radius about the vertices' centroid).
    ``index``: the obstacle's position in the mission file, circles first then polygons;
    ``names``: the file's names, in file order.

    ``influence_m`` is the APF repulsion's range rho_0 beyond the keep-out boundary and
    ``gain`` its eta (m^3/s^2, Khatib's FIRAS term, docs/obstacles.md); ``buffer_m`` the
    clearance the turning-circle guard keeps; ``dt`` the control period (s) it predicts over;
    ``repulsion`` / ``guard`` switch the two terms.
    """

    circles: FloatArray
    vertices: FloatArray
    starts: IntArray
    margins: FloatArray
    bounds: FloatArray
    index: IntArray
    names: tuple[str, ...]
    influence_m: float = 150.0
    gain: float = 1.4e5
    buffer_m: float = 10.0
    dt: float = 0.1
    repulsion: bool = True
    guard: bool = True
    _polys: tuple[FloatArray, ...] = field(default=(), repr=False, compare=False)

    @property
    def count(self) -> int:
        return len(self.names)

    @property
    def polygons(self) -> tuple[FloatArray, ...]:
        """Each polygon's vertices (m, 2)."""
        return self._polys


def obstacle_field(
    circles: Sequence[tuple[float, float, float, float]] = (),
    polygons: Sequence[tuple[Sequence[tuple[float, float]], float]] = (),
    names: Sequence[str] | None = None,
    order: Sequence[int] | None = None,
    **params: float | bool,
) -> ObstacleField:
    """Build a field from circles ``(north, east, radius, margin)`` and polygons
    ``(vertices, margin)``. ``order``: the file index of each obstacle, circles first then
    polygons (default: that order). ``params``: the :class:`ObstacleField` parameters."""
    c = np.array([(n, e, r + mg) for n, e, r, mg in circles], dtype=np.float64).reshape(-1, 3)
    polys = tuple(np.asarray(v, dtype=np.float64).reshape(-1, 2) for v, _ in polygons)
    starts = np.zeros(len(polys) + 1, dtype=np.intp)
    for k, p in enumerate(polys):
        starts[k + 1] = starts[k] + p.shape[0]
    verts = np.concatenate(polys) if polys else np.zeros((0, 2))
    margins = np.array([mg for _, mg in polygons], dtype=np.float64)
    bounds = np.zeros((len(polys), 3))
    for k, p in enumerate(polys):
        centre = p.mean(axis=0)
        bounds[k] = (centre[0], centre[1], float(np.hypot(*(p - centre).T).max()))
    total = c.shape[0] + len(polys)
    idx = np.arange(total, dtype=np.intp) if order is None else np.asarray(order, dtype=np.intp)
    labels = tuple(names) if names is not None else tuple(f"obstacles[{k}]" for k in range(total))
    return ObstacleField(
        circles=c,
        vertices=np.ascontiguousarray(verts),
        starts=starts,
        margins=margins,
        bounds=bounds,
        index=idx,
        names=labels,
        _polys=polys,
        **params,  # type: ignore[arg-type]
    )


# --- signed distances ----------------------------------------------------------------------


def _polygon_distance(p: FloatArray, poly: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(n,) distance to the boundary, (n, 2) nearest boundary point, (n,) inside (bool as 1.0)."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    d = b - a
    length2 = np.maximum(np.sum(d * d, axis=1), _TINY)
    t = np.clip(((p[:, None, :] - a[None]) * d[None]).sum(axis=2) / length2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * d[None]
    dist = np.sqrt(np.sum((p[:, None, :] - nearest) ** 2, axis=2))
    k = np.argmin(dist, axis=1)
    rows = np.arange(p.shape[0])
    px, py = p[:, 0:1], p[:, 1:2]
    straddle = (a[None, :, 1] > py) != (b[None, :, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = d[None, :, 0] * (py - a[None, :, 1]) / (d[None, :, 1]) + a[None, :, 0]
    inside = (np.sum(straddle & (px < x_cross), axis=1) % 2 == 1).astype(np.float64)
    return dist[rows, k], nearest[rows, k], inside


def signed_distance(points: ArrayLike, obstacles: ObstacleField) -> tuple[FloatArray, FloatArray]:
    """Signed distance (n, K) of each point to each keep-out zone (module docstring), K in
    file order, and the outward unit normal (n, K, 2) at the nearest boundary point (from the
    obstacle towards the point; north for a point at a circle's centre)."""
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    n, total = p.shape[0], obstacles.count
    sd = np.full((n, total), np.inf)
    normal = np.zeros((n, total, 2))
    c = obstacles.circles
    for k in range(c.shape[0]):
        r = p - c[k, :2]
        d = np.sqrt(np.sum(r * r, axis=1))
        col = obstacles.index[k]
        sd[:, col] = d - c[k, 2]
        ok = d > _TINY
        normal[ok, col] = r[ok] / d[ok, None]
        normal[~ok, col] = (1.0, 0.0)
    for k, poly in enumerate(obstacles.polygons):
        dist, nearest, inside = _polygon_distance(p, poly)
        col = obstacles.index[c.shape[0] + k]
        sign = np.where(inside > 0.5, -1.0, 1.0)
        sd[:, col] = sign * dist - obstacles.margins[k]
        r = (p - nearest) * sign[:, None]
        ok = dist > _TINY
        normal[ok, col] = r[ok] / dist[ok, None]
        normal[~ok, col] = (1.0, 0.0)
    return sd, normal


def clearance(points: ArrayLike, obstacles: ObstacleField) -> FloatArray:
    """(n,) signed distance of each point to the nearest keep-out zone (inf without any)."""
    sd, _ = signed_distance(points, obstacles)
    return sd.min(axis=1) if obstacles.count else np.full(sd.shape[0], np.inf)


def _point_segment(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distance from points p to segments a-b, broadcasting over the leading axes."""
    d = b - a
    length2 = np.maximum(np.sum(d * d, axis=-1), _TINY)
    t = np.clip(np.sum((p - a) * d, axis=-1) / length2, 0.0, 1.0)
    q = a + t[..., None] * d
    out: FloatArray = np.sqrt(np.sum((p - q) ** 2, axis=-1))
    return out


def _orient(o: FloatArray, u: FloatArray, w: FloatArray) -> FloatArray:
    out: FloatArray = (u[..., 0] - o[..., 0]) * (w[..., 1] - o[..., 1]) - (
        u[..., 1] - o[..., 1]
    ) * (w[..., 0] - o[..., 0])
    return out


def segment_clearance_each(
    starts: ArrayLike, ends: ArrayLike, obstacles: ObstacleField
) -> FloatArray:
    """(Q, K) the smallest signed distance to each keep-out zone (file order) along each
    straight segment start -> end (negative when the segment enters it; a segment crossing a
    polygon gets minus that polygon's margin or less)."""
    p = np.atleast_2d(np.asarray(starts, dtype=np.float64))
    q = np.atleast_2d(np.asarray(ends, dtype=np.float64))
    out = np.full((p.shape[0], obstacles.count), np.inf)
    c = obstacles.circles
    if c.shape[0]:
        d = _point_segment(c[None, :, :2], p[:, None, :], q[:, None, :]) - c[None, :, 2]
        out[:, obstacles.index[: c.shape[0]]] = d
    for k, poly in enumerate(obstacles.polygons):
        a = poly[None]
        b = np.roll(poly, -1, axis=0)[None]
        P, Q = p[:, None, :], q[:, None, :]
        dist = np.minimum.reduce(
            [
                _point_segment(P, a, b),
                _point_segment(Q, a, b),
                _point_segment(a, P, Q),
                _point_segment(b, P, Q),
            ]
        ).min(axis=1)
        d1, d2 = _orient(a, b, P), _orient(a, b, Q)
        d3, d4 = _orient(P, Q, a), _orient(P, Q, b)
        crosses = ((d1 * d2 < 0) & (d3 * d4 < 0)).any(axis=1)
        _, _, inside_p = _polygon_distance(p, poly)
        blocked = crosses | (inside_p > 0.5)
        out[:, obstacles.index[c.shape[0] + k]] = (
            np.where(blocked, -dist, dist) - obstacles.margins[k]
        )
    return out


def segment_clearance(starts: ArrayLike, ends: ArrayLike, obstacles: ObstacleField) -> FloatArray:
    """(Q,) :func:`segment_clearance_each` over every zone: the segment's clearance (inf
    without zones)."""
    each = segment_clearance_each(starts, ends, obstacles)
    return each.min(axis=1) if obstacles.count else np.full(each.shape[0], np.inf)


# --- the sub-goal planner ------------------------------------------------------------------


def _candidate_nodes(obstacles: ObstacleField, delta: float) -> FloatArray:
    """Points around each keep-out zone at ``delta`` beyond it: 8 about each circle (the
    vertices of a circumscribed octagon) and, at each convex vertex of a polygon, the points
    off its two edges' outward normals and on its bisector (the miter point)."""
    pts: list[FloatArray] = []
    c = obstacles.circles
    ang = np.arange(8) * (2 * math.pi / 8) + math.pi / 8
    for k in range(c.shape[0]):
        r = (c[k, 2] + delta) / math.cos(math.pi / 8)
        pts.append(c[k, :2] + r * np.stack([np.cos(ang), np.sin(ang)], axis=1))
    for k, poly in enumerate(obstacles.polygons):
        d = delta + obstacles.margins[k]
        area = 0.5 * float(
            np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
        )
        sense = 1.0 if area > 0 else -1.0  # +1: counter-clockwise in the (north, east) plane
        m = poly.shape[0]
        for i in range(m):
            prev, cur, nxt = poly[i - 1], poly[i], poly[(i + 1) % m]
            e1, e2 = cur - prev, nxt - cur
            turn = sense * (e1[0] * e2[1] - e1[1] * e2[0])
            if turn <= 0:  # reflex (concave) vertex: no shortest path bends there
                continue
            n1 = sense * np.array([e1[1], -e1[0]]) / max(float(np.hypot(*e1)), _TINY)
            n2 = sense * np.array([e2[1], -e2[0]]) / max(float(np.hypot(*e2)), _TINY)
            pts.append(np.stack([cur + d * n1, cur + d * n2]))
            bis = n1 + n2
            bn = float(np.hypot(*bis))
            if bn > _TINY:
                cos_half = bn / 2.0
                if cos_half > 0.25:
                    pts.append((cur + d / cos_half * bis / bn)[None])
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def plan_path(
    start: ArrayLike,
    goal: ArrayLike,
    obstacles: ObstacleField,
    clearance_m: float,
    strict_ends: bool = False,
) -> tuple[tuple[float, float], ...] | None:
    """The shortest path start -> goal whose straight legs keep ``clearance_m`` from every
    keep-out zone (the visibility graph of the zones grown by the clearance, Lozano-Perez and
    Wesley 1979; docs/obstacles.md), as its waypoints after ``start`` (the last is ``goal``);
    None when there is none at that clearance. The start and the goal themselves need only be
    outside the keep-out zones: the first and the last leg are checked for a clearance of 0;
    with ``strict_ends`` for ``clearance_m`` too, or, from (to) an end nearer a zone than
    that, for the end's own clearance (the escapes: a first leg through a gap narrower than
    the clearance is a gap the vehicle cannot fly, however clear its start)."""
    s = np.asarray(start, dtype=np.float64).reshape(2)
    g = np.asarray(goal, dtype=np.float64).reshape(2)
    if obstacles.count == 0:
        return ((float(g[0]), float(g[1])),)
    nodes = _candidate_nodes(obstacles, clearance_m * 1.02)
    if nodes.shape[0]:
        nodes = nodes[clearance(nodes, obstacles) >= clearance_m]
    pts = np.concatenate([s[None], g[None], nodes])
    m = pts.shape[0]
    i, j = np.triu_indices(m, 1)
    clear = segment_clearance(pts[i], pts[j], obstacles)
    # Legs from the start or to the goal: outside the keep-out zones is enough, or as clear
    # as the end they touch (strict_ends).
    if strict_ends:
        own = np.clip(clearance(pts[:2], obstacles), 0.0, clearance_m) - 1e-6
        need = np.full(i.shape, clearance_m)
        need = np.where(i <= 1, np.minimum(need, own[np.minimum(i, 1)]), need)
        need = np.where(j <= 1, np.minimum(need, own[np.minimum(j, 1)]), need)
    else:
        need = np.where((i <= 1) | (j <= 1), 0.0, clearance_m)
    ok = clear >= need
    if ok[0] and clear[0] >= 0.0:  # the straight line
        return ((float(g[0]), float(g[1])),)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(m)]
    length = np.hypot(*(pts[j] - pts[i]).T)
    for a, b, w in zip(i[ok], j[ok], length[ok], strict=True):
        adj[a].append((int(b), float(w)))
        adj[b].append((int(a), float(w)))
    dist = np.full(m, np.inf)
    prev = np.full(m, -1, dtype=np.intp)
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, a = heapq.heappop(heap)
        if d > dist[a]:
            continue
        if a == 1:
            break
        for b, w in adj[a]:
            if d + w < dist[b]:
                dist[b] = d + w
                prev[b] = a
                heapq.heappush(heap, (d + w, b))
    if not np.isfinite(dist[1]):
        return None
    path = []
    k = 1
    while k != 0:
        path.append((float(pts[k, 0]), float(pts[k, 1])))
        k = int(prev[k])
    return tuple(reversed(path))


def plan_path_graded(
    start: ArrayLike,
    goal: ArrayLike,
    obstacles: ObstacleField,
    clearances: Sequence[float],
    slack: float = 1.25,
    strict_ends: bool = False,
) -> tuple[tuple[tuple[float, float], ...], float] | None:
    """:func:`plan_path` at each clearance of ``clearances`` (largest first): the path of the
    largest clearance that is at most ``slack`` times as long as the shortest found (a wide
    berth is worth a little length, not a detour round the whole field), and that clearance;
    None if no clearance has a path. ``strict_ends`` as in :func:`plan_path`."""
    s = np.asarray(start, dtype=np.float64).reshape(2)
    found: list[tuple[tuple[tuple[float, float], ...], float, float]] = []
    for c in clearances:
        path = plan_path(start, goal, obstacles, c, strict_ends)
        if path is not None:
            pts = np.concatenate([s[None], np.asarray(path)])
            found.append((path, c, float(np.hypot(*np.diff(pts, axis=0).T).sum())))
    if not found:
        return None
    shortest = min(f[2] for f in found)
    path, c, _ = next(f for f in found if f[2] <= slack * shortest)
    return path, c
