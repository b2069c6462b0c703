"""Point-mass vehicle model (docs/algorithm.md §3, paper eq. 1-3).

``x' = v``, ``v' = u`` with ``|u| <= u_max`` and ``v_min <= |v| <= v_max`` (``v_min`` > 0 for
fixed-wing vehicles, 0 for multirotors). Integration is semi-implicit Euler, velocity first and then
position with the new velocity (docs/algorithm.md §8: explicit Euler is unstable with the gains).

The in-process simulator and ``sitl_mock`` both step vehicles with :func:`step_point_mass`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_TINY = 1e-12


def norms(vectors: FloatArray) -> FloatArray:
    """Row norms of an ``(n, dim)`` array, shape ``(n,)``."""
    out: FloatArray = np.sqrt(np.einsum("ij,ij->i", vectors, vectors))
    return out


def clip(x: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> FloatArray:
    """``np.clip(x, lo, hi)`` by its definition, ``minimum(maximum(x, lo), hi)``, without its
    Python wrapper: 2 against 6 us at five vehicles, and the mock's step clips a dozen times
    50 times a simulated second."""
    out: FloatArray = np.minimum(np.maximum(x, lo), hi)
    return out


def finite(x: ArrayLike, fill: float = 0.0) -> FloatArray:
    """``x`` with every NaN and infinity replaced by ``fill``: what ``np.nan_to_num`` was used
    for here (it maps infinities to the largest floats instead), at a fifth of its cost (4
    against 20 us at five vehicles)."""
    a = np.asarray(x, dtype=np.float64)
    out: FloatArray = np.where(np.isfinite(a), a, fill)
    return out


def saturate(vectors: FloatArray, limit: ArrayLike) -> FloatArray:
    """Scale each row of ``vectors`` (n, dim) down to norm ``limit`` (scalar or (n,)) if larger.

    Eq. (2)-(3): a vector longer than the limit keeps its direction and gets the limit's length.
    """
    n = norms(vectors)
    scale = np.minimum(1.0, np.asarray(limit, dtype=np.float64) / np.maximum(n, _TINY))
    out: FloatArray = vectors * scale[:, None]
    return out


def clamp_speed(
    velocities: FloatArray,
    v_min: ArrayLike,
    v_max: ArrayLike,
    heading_hint: FloatArray | None = None,
) -> FloatArray:
    """Keep each row's speed in ``[v_min, v_max]`` (scalars or shape (n,)), direction unchanged.

    A vehicle that must fly (``v_min > 0``) but has a zero velocity takes the direction of
    ``heading_hint`` (n, dim) when given, else north.
    """
    speed = norms(velocities)
    target = clip(speed, v_min, v_max)
    stopped = speed <= _TINY
    if not (stopped & (target > 0.0)).any():
        out: FloatArray = velocities * (target / np.maximum(speed, _TINY))[:, None]
        return out
    direction = velocities / np.maximum(speed, _TINY)[:, None]
    fallback = np.zeros_like(velocities)
    fallback[:, 0] = 1.0
    if heading_hint is not None:
        hn = norms(heading_hint)
        ok = hn > _TINY
        fallback[ok] = heading_hint[ok] / hn[ok, None]
    direction[stopped] = fallback[stopped]
    out = direction * target[:, None]
    return out


def step_point_mass(
    positions: FloatArray,
    velocities: FloatArray,
    accelerations: FloatArray,
    dt: float,
    v_min: ArrayLike,
    v_max: ArrayLike,
    u_max: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """Advance every vehicle by ``dt`` seconds; returns new ``(positions, velocities)``.

    ``positions``, ``velocities``, ``accelerations``: (n, dim). The acceleration is saturated to
    ``u_max``, the new velocity clamped to ``[v_min, v_max]``, then the position advances with
    the new velocity (semi-implicit Euler, docs/algorithm.md §8).
    """
    u = saturate(accelerations, u_max)
    v_new = clamp_speed(velocities + u * dt, v_min, v_max, heading_hint=velocities)
    return positions + v_new * dt, v_new
