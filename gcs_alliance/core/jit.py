"""The numba decorator every compiled kernel of the core uses, and the floors they share.

Kept apart so that the kernels of :mod:`gcs_alliance.core.kernels` (the control law and the
step metrics), :mod:`gcs_alliance.core.obstacle_kernels` (the no-fly zones) and
:mod:`gcs_alliance.core.comms` compile the same way without importing one another."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

TINY = 1e-9
SAT_TINY = 1e-12  # dynamics.saturate's floor on the norm

_F = TypeVar("_F", bound=Callable[..., Any])


def jit(fn: _F) -> _F:
    """numba.njit, cached on disk, typed for mypy as the function it compiles."""
    return cast(_F, numba.njit(cache=True, nogil=True)(fn))
