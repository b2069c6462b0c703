"""Fence geometry and the in-flight setpoint clip (gcs_alliance.core.fence)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gcs_alliance.core.fence import (
    circle_inside,
    clip_setpoint_to_fence,
    distance_to_boundary,
    inside,
    segment_inside,
    self_intersections,
    signed_area,
)

SQUARE = np.array([[0.0, 0.0], [0.0, 100.0], [100.0, 100.0], [100.0, 0.0]])
# an L shape (concave): the square minus its north-east quarter
ELL = np.array([[0, 0], [0, 100], [50, 100], [50, 50], [100, 50], [100, 0]], dtype=float)


def test_inside_and_distances() -> None:
    assert inside([[50, 50], [150, 50], [0, 50], [75, 75]], ELL).tolist() == [
        True, False, True, False,
    ]  # fmt: skip
    assert_allclose(distance_to_boundary([[50, 50], [10, 20]], SQUARE), [50, 10])
    assert signed_area(SQUARE) == -signed_area(SQUARE[::-1])
    assert abs(signed_area(SQUARE)) == 10_000


def test_legs_and_circles() -> None:
    # both ends inside the L but the leg cuts the missing quarter
    assert not segment_inside([[40, 90]], [[90, 40]], ELL)[0]
    assert segment_inside([[10, 10]], [[40, 90]], ELL)[0]
    assert circle_inside((50, 50), 49, SQUARE) and not circle_inside((50, 50), 51, SQUARE)


def test_self_intersections() -> None:
    assert self_intersections(SQUARE) == [] and self_intersections(ELL) == []
    assert self_intersections([[0, 0], [100, 100], [0, 100], [100, 0]]) == [(0, 2)]


def test_setpoint_inside_is_kept() -> None:
    v, clipped = clip_setpoint_to_fence([[50, 50]], [[5, -3]], SQUARE, 1.0)
    assert_allclose(v, [[5, -3]])
    assert clipped.tolist() == [False]


def test_setpoint_leaving_slides_along_the_fence() -> None:
    # 2 m from the east edge, flying north-east: the east component goes, the north stays
    v, clipped = clip_setpoint_to_fence([[50, 98]], [[4, 4]], SQUARE, 1.0)
    assert clipped.tolist() == [True]
    assert_allclose(v, [[4, 0]], atol=1e-12)


def test_setpoint_into_a_corner_stops() -> None:
    v, clipped = clip_setpoint_to_fence([[99, 99]], [[5, 5]], SQUARE, 1.0)
    assert clipped[0] and np.all(np.abs(v) < 1e-12)


def test_margin_is_kept() -> None:
    v, clipped = clip_setpoint_to_fence([[50, 85]], [[0, 10]], SQUARE, 1.0, margin_m=10.0)
    assert clipped[0] and v[0, 1] <= 1e-12


def test_outside_flies_back_in_at_the_same_speed() -> None:
    v, clipped = clip_setpoint_to_fence([[50, 110]], [[3, 4]], SQUARE, 1.0)
    assert clipped[0]
    assert_allclose(v, [[0, -5]], atol=1e-12)


def test_shapes_checked() -> None:
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        clip_setpoint_to_fence([[0, 0]], [[1, 1], [2, 2]], SQUARE, 1.0)
    with pytest.raises(ValueError, match="fence"):
        clip_setpoint_to_fence([[0, 0]], [[1, 1]], SQUARE[:2], 1.0)


COORD = st.floats(1.0, 99.0)
VEL = st.floats(-30.0, 30.0)


@settings(max_examples=300, derandomize=True, deadline=None)
@given(st.lists(st.tuples(COORD, COORD, VEL, VEL), min_size=1, max_size=20), st.booleans())
def test_clipped_setpoints_never_leave_the_fence(
    rows: list[tuple[float, float, float, float]], concave: bool
) -> None:
    """From any point inside, one control period at the clipped velocity stays inside."""
    fence = ELL if concave else SQUARE
    a = np.array(rows)
    p, v = a[:, :2], a[:, 2:]
    keep = inside(p, fence)
    p, v = p[keep], v[keep]
    if len(p) == 0:
        return
    out, clipped = clip_setpoint_to_fence(p, v, fence, 0.5)
    assert segment_inside(p, p + out * 0.5, fence).all()
    assert np.all(np.linalg.norm(out, axis=1) <= np.linalg.norm(v, axis=1) + 1e-9)
    assert_allclose(out[~clipped], v[~clipped])
