"""Formation shapes and slot assignment (docs/algorithm.md §1 and §8).

A formation is the set of desired relative positions ``p_i`` of an alliance's members
(docs/algorithm.md §1). :func:`formation_offsets` lays the ``n`` slots out in the *heading frame*
(``forward``, ``right``; forward points along ``heading``) and rotates them into the mission
frame (``north``, ``east``); ``heading`` is in radians, 0 = north, pi/2 = east. Every result is
an ``(n, 2)`` array of ``[north, east]`` metres relative to the formation's reference point,
and every shape keeps all pairwise slot distances >= ``spacing`` (up to rounding). With
``n == 1`` every generated shape is the single slot (0, 0).

Shapes (``spacing`` = s, ``arm_angle`` = a, measured from the heading towards the right):

- ``"v"``: slot 0, the apex, at the reference point; then the two arms alternately, slot
  ``2k-1`` at ``k * step`` along ``heading + a`` and slot ``2k`` at ``k * step`` along
  ``heading - a``. ``a > pi/2`` makes the arms trail behind the apex (the default, 3pi/4, is
  the classic V flying apex first); ``a < pi/2`` makes them reach forward (the paper's start,
  docs/algorithm.md §10, is heading pi/4 with a = pi/4). ``step = s`` unless the arms are less than
  60 degrees apart, then it is widened to ``s / (2 sin(angle / 2))`` so that the two slots of a
  rung stay ``s`` apart.
- ``"wedge"``: the V filled in: rows of a triangular lattice behind the apex (row r, r >= 0,
  is ``r * s * sqrt(3) / 2`` behind the apex and holds up to r + 1 slots ``s`` apart, centred
  on the axis); rows fill from the apex back, each row from the centre outwards, right side
  first. ``arm_angle`` is not used (the lattice's edges trail at +/- 150 degrees).
- ``"line"``: abreast, perpendicular to the heading, centred on the reference point; slot k at
  ``(k - (n - 1) / 2) * s`` to the right.
- ``"column"``: one behind the other along the heading; slot k at ``k * s`` behind.
- ``"echelon"``: one arm of the V: slot k at ``k * s`` along ``heading + a``; with the default
  a = 3pi/4 each next slot is ``s / sqrt(2)`` back and ``s / sqrt(2)`` to the right.
- ``"zigzag"``: along the heading axis, members alternate left and right of the axis by
  ``s / 2``; slot k is ``k * s / 2`` behind the reference point, on the left for even k and on
  the right for odd k. Consecutive slots are ``s * sqrt(5) / 2`` apart, slots k and k + 2
  exactly ``s`` apart (the tightest zigzag that keeps the spacing).
- ``"circle"``: n slots on a circle centred on the reference point whose chord between
  neighbours is ``s`` (radius ``s / (2 sin(pi / n))``); slot 0 straight ahead, then clockwise
  (towards the right). One slot sits at the centre.
- ``"grid"``: ``ceil(sqrt(n))`` columns, rows ``s`` apart, filled row by row from the front
  left, centred on the reference point (the centre of the full rectangle).
- ``"offsets"``: an explicit ``(m, 2)`` array of ``[forward, right]`` metres in the heading
  frame, ``m >= n``; the first n rows are used. No spacing is enforced.

:func:`assign_slots` gives each member the slot that minimises the total distance (docs/algorithm.md
issue 2: "so that members do not cross": a minimum-total-distance assignment never has two
straight paths that properly cross, by the triangle inequality).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_SQRT3_2 = float(np.sqrt(3.0) / 2.0)


def _rotate_to_mission(local: FloatArray, heading: float) -> FloatArray:
    """Rotate ``[forward, right]`` rows (heading frame) into ``[north, east]`` (mission frame)."""
    c, s = np.cos(heading), np.sin(heading)
    forward, right = local[:, 0], local[:, 1]
    return np.column_stack((forward * c - right * s, forward * s + right * c))


def _direction(angle: float) -> FloatArray:
    """Unit vector in the heading frame at ``angle`` radians from forward towards the right."""
    return np.array([np.cos(angle), np.sin(angle)])


def _v(n: int, spacing: float, arm_angle: float) -> FloatArray:
    between = 2.0 * min(arm_angle, np.pi - arm_angle)  # angle between the two arms
    rung = 2.0 * np.sin(between / 2.0)  # distance of a rung's two slots per unit step
    step = spacing / min(1.0, rung)
    k = np.arange(n)
    rank = (k + 1) // 2  # 0, 1, 1, 2, 2, ...
    side = np.where(k % 2 == 1, 1.0, -1.0)  # odd slots on the +arm_angle arm
    angles = side * arm_angle
    local: FloatArray = np.column_stack((np.cos(angles), np.sin(angles))) * (rank * step)[:, None]
    local[0] = 0.0
    return local


def _wedge(n: int, spacing: float, arm_angle: float) -> FloatArray:
    del arm_angle
    rows: list[tuple[float, float]] = []
    r = 0
    while len(rows) < n:
        lateral = np.arange(r + 1) - r / 2.0  # r + 1 slots, centred on the axis
        order = np.lexsort((-lateral, np.abs(lateral)))  # centre out, right first
        rows.extend((-r * spacing * _SQRT3_2, float(lateral[i] * spacing)) for i in order)
        r += 1
    return np.asarray(rows[:n], dtype=np.float64).reshape(n, 2)


def _line(n: int, spacing: float, arm_angle: float) -> FloatArray:
    del arm_angle
    return np.column_stack((np.zeros(n), (np.arange(n) - (n - 1) / 2.0) * spacing))


def _column(n: int, spacing: float, arm_angle: float) -> FloatArray:
    del arm_angle
    return np.column_stack((-np.arange(n) * spacing, np.zeros(n)))


def _echelon(n: int, spacing: float, arm_angle: float) -> FloatArray:
    return np.arange(n)[:, None] * spacing * _direction(arm_angle)[None, :]


def _zigzag(n: int, spacing: float, arm_angle: float) -> FloatArray:
    del arm_angle
    k = np.arange(n)
    return np.column_stack((-k * spacing / 2.0, np.where(k % 2 == 0, -0.5, 0.5) * spacing))


def _circle(n: int, spacing: float, arm_angle: float) -> FloatArray:
    del arm_angle
    if n == 1:
        return np.zeros((1, 2))
    radius = spacing / (2.0 * np.sin(np.pi / n))
    angles = 2.0 * np.pi * np.arange(n) / n
    slots: FloatArray = radius * np.column_stack((np.cos(angles), np.sin(angles)))
    return slots


def _grid(n: int, spacing: float, arm_angle: float) -> FloatArray:
    del arm_angle
    cols = int(np.ceil(np.sqrt(n))) if n > 0 else 1
    rows = -(-n // cols)
    k = np.arange(n)
    row, col = k // cols, k % cols
    return np.column_stack(
        (-(row - (rows - 1) / 2.0) * spacing, (col - (cols - 1) / 2.0) * spacing)
    )


_SHAPES: dict[str, Callable[[int, float, float], FloatArray]] = {
    "v": _v,
    "wedge": _wedge,
    "line": _line,
    "column": _column,
    "echelon": _echelon,
    "zigzag": _zigzag,
    "circle": _circle,
    "grid": _grid,
}

#: Every shape name :func:`formation_offsets` accepts.
SHAPES: tuple[str, ...] = (*_SHAPES, "offsets")


def formation_offsets(
    shape: str,
    n: int,
    spacing: float,
    heading: float,
    *,
    arm_angle: float = 3.0 * np.pi / 4.0,
    offsets: ArrayLike | None = None,
) -> FloatArray:
    """Slot positions ``(n, 2)`` ``[north, east]`` in metres of an ``n``-member formation.

    ``spacing`` in metres (> 0, the minimum distance between slots), ``heading`` in radians
    (0 = north, pi/2 = east), ``arm_angle`` in radians in (0, pi) for ``"v"`` and
    ``"echelon"``, ``offsets`` an ``(m, 2)`` ``[forward, right]`` array for ``"offsets"``.
    The shapes are described in the module docstring. Raises ``ValueError`` on an unknown
    shape (naming the valid ones) or an invalid argument.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    if not np.isfinite(heading):
        raise ValueError(f"heading must be finite, got {heading}")
    if shape == "offsets":
        if offsets is None:
            raise ValueError('shape "offsets" needs the offsets argument, an (m, 2) array')
        table = np.asarray(offsets, dtype=np.float64)
        if table.ndim != 2 or table.shape[1] != 2:
            raise ValueError(f"offsets must have shape (m, 2), got {table.shape}")
        if table.shape[0] < n:
            raise ValueError(f"offsets has {table.shape[0]} rows, the formation needs {n}")
        if not np.all(np.isfinite(table)):
            raise ValueError("offsets must be finite")
        return _rotate_to_mission(table[:n].copy(), heading)
    layout = _SHAPES.get(shape)
    if layout is None:
        raise ValueError(f"unknown formation shape {shape!r}; valid shapes: {', '.join(SHAPES)}")
    if not (np.isfinite(spacing) and spacing > 0.0):
        raise ValueError(f"spacing must be > 0 m, got {spacing}")
    if not 0.0 < arm_angle < np.pi:
        raise ValueError(f"arm_angle must be in (0, pi) rad, got {arm_angle}")
    if n <= 1:
        return np.zeros((n, 2))  # a lone member sits on the reference point, whatever the shape
    return _rotate_to_mission(layout(n, float(spacing), float(arm_angle)), heading)


def assign_slots(positions: ArrayLike, slots: ArrayLike) -> IntArray:
    """Slot index per member, ``(n,)``, minimising the total Euclidean member-slot distance.

    ``positions``: ``(n, d)`` members, ``slots``: ``(m, d)`` with ``m >= n``, same frame and
    units. Solved exactly by ``scipy.optimize.linear_sum_assignment``; distinct members get
    distinct slots, and no two straight member-to-slot paths properly cross.
    """
    x = np.asarray(positions, dtype=np.float64)
    s = np.asarray(slots, dtype=np.float64)
    if x.ndim != 2 or s.ndim != 2 or x.shape[1] != s.shape[1]:
        raise ValueError(f"positions (n, d) and slots (m, d) must agree, got {x.shape}, {s.shape}")
    if s.shape[0] < x.shape[0]:
        raise ValueError(f"{x.shape[0]} members need at least as many slots, got {s.shape[0]}")
    if x.shape[0] == 0:
        return np.zeros(0, dtype=np.intp)
    rows, cols = linear_sum_assignment(cdist(x, s))
    out = np.empty(x.shape[0], dtype=np.intp)
    out[rows] = cols
    return out
