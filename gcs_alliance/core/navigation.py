"""Where a leader flies (docs/algorithm.md §8, navigation; the paper has none).

A goal is plain data; :func:`nav_velocity` turns it into the velocity the leader should fly at
cruise speed. Followers never navigate: they feel the goal through the consensus law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs_alliance.core.dynamics import FloatArray

_TINY = 1e-9


@dataclass(frozen=True)
class Heading:
    """Fly a constant course, radians (0 north, pi/2 east)."""

    heading: float


@dataclass(frozen=True)
class GoTo:
    """Fly straight to a point (north, east), metres."""

    point: tuple[float, float]


@dataclass(frozen=True)
class Orbit:
    """Circle ``center`` at ``radius`` metres; ``direction`` +1 clockwise seen from above
    (north to east), -1 anticlockwise."""

    center: tuple[float, float]
    radius: float
    direction: int = 1


@dataclass(frozen=True)
class Hold:
    """Stop over a point (multirotors; a fixed-wing cannot, and orbits instead)."""

    point: tuple[float, float]


Goal = Heading | GoTo | Orbit | Hold


def _unit(v: FloatArray) -> FloatArray:
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > _TINY else np.array([1.0, 0.0])


def nav_velocity(goal: Goal, position: FloatArray, speed: float) -> FloatArray:
    """The velocity (2,) a leader at ``position`` (2,) should fly to pursue ``goal``.

    Orbits use a vector field that converges to the circle: the tangent plus a radial
    correction proportional to the relative radius error (capped), scaled to ``speed``.
    """
    if isinstance(goal, Heading):
        return speed * np.array([np.cos(goal.heading), np.sin(goal.heading)])
    if isinstance(goal, GoTo):
        return speed * _unit(np.asarray(goal.point) - position)
    if isinstance(goal, Hold):
        to = np.asarray(goal.point) - position
        dist = float(np.hypot(to[0], to[1]))
        # Slow down over the last 2 * speed metres (a 2 s time constant).
        return _unit(to) * min(speed, dist / 2.0)
    r = position - np.asarray(goal.center)
    d = float(np.hypot(r[0], r[1]))
    e_r = r / d if d > _TINY else np.array([1.0, 0.0])
    e_t = goal.direction * np.array([-e_r[1], e_r[0]])
    correction = float(np.clip(-(d - goal.radius) / (0.5 * goal.radius), -2.0, 2.0))
    return speed * _unit(e_t + correction * e_r)
