"""Formation shapes and slot assignment (docs/algorithm.md §1, 8, 10)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.spatial.distance import pdist

from gcs_alliance.core.formations import SHAPES, assign_slots, formation_offsets

GENERATED = [s for s in SHAPES if s != "offsets"]


def as_set(slots: np.ndarray) -> set[tuple[float, float]]:
    return {(round(float(a), 6) + 0.0, round(float(b), 6) + 0.0) for a, b in slots}


def test_paper_start_is_a_v_with_forward_arms() -> None:
    slots = formation_offsets("v", 5, 100.0, np.pi / 4, arm_angle=np.pi / 4)
    assert as_set(slots) == {(0, 0), (100, 0), (200, 0), (0, 100), (0, 200)}
    assert_allclose(slots[0], [0.0, 0.0])


def test_default_v_trails_behind_the_apex() -> None:
    slots = formation_offsets("v", 3, 100.0, 0.0)
    s = 100.0 / np.sqrt(2.0)
    assert_allclose(slots, [[0, 0], [-s, s], [-s, -s]], atol=1e-9)


def test_line_column_zigzag_heading_north() -> None:
    assert_allclose(formation_offsets("line", 3, 50.0, 0.0), [[0, -50], [0, 0], [0, 50]])
    assert_allclose(formation_offsets("column", 3, 50.0, 0.0), [[0, 0], [-50, 0], [-100, 0]])
    assert_allclose(
        formation_offsets("zigzag", 4, 100.0, 0.0),
        [[0, -50], [-50, 50], [-100, -50], [-150, 50]],
    )


def test_heading_east_rotates_forward_to_east_and_right_to_south() -> None:
    slots = formation_offsets("column", 2, 10.0, np.pi / 2)
    assert_allclose(slots, [[0, 0], [0, -10]], atol=1e-9)  # second slot behind = west
    line = formation_offsets("line", 2, 10.0, np.pi / 2)
    assert_allclose(line, [[5, 0], [-5, 0]], atol=1e-9)  # left of east = north


def test_echelon_steps_back_and_right() -> None:
    slots = formation_offsets("echelon", 3, 100.0, 0.0)
    s = 100.0 / np.sqrt(2.0)
    assert_allclose(slots, [[0, 0], [-s, s], [-2 * s, 2 * s]], atol=1e-9)


def test_circle_chord_is_the_spacing() -> None:
    slots = formation_offsets("circle", 6, 80.0, 0.3)
    radius = np.hypot(slots[:, 0], slots[:, 1])
    assert_allclose(radius, 80.0)  # hexagon: radius = chord
    assert_allclose(np.linalg.norm(slots - np.roll(slots, 1, axis=0), axis=1), 80.0)


def test_grid_is_centred() -> None:
    slots = formation_offsets("grid", 9, 10.0, 0.0)
    assert_allclose(slots.mean(axis=0), [0.0, 0.0], atol=1e-9)
    assert_allclose(slots[0], [10.0, -10.0])


def test_wedge_rows_fill_from_the_apex() -> None:
    slots = formation_offsets("wedge", 3, 100.0, 0.0)
    h = 100.0 * np.sqrt(3.0) / 2.0
    assert_allclose(slots, [[0, 0], [-h, 50], [-h, -50]], atol=1e-9)


def test_explicit_offsets_take_the_first_rows_in_the_heading_frame() -> None:
    table = [[10.0, 0.0], [0.0, 5.0], [99.0, 99.0]]
    slots = formation_offsets("offsets", 2, 1.0, np.pi, offsets=table)
    assert_allclose(slots, [[-10.0, 0.0], [0.0, -5.0]], atol=1e-9)
    with pytest.raises(ValueError, match="3 rows"):
        formation_offsets("offsets", 4, 1.0, 0.0, offsets=table)
    with pytest.raises(ValueError, match="needs the offsets"):
        formation_offsets("offsets", 1, 1.0, 0.0)


def test_unknown_shape_names_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"valid shapes: v, wedge, line.*offsets"):
        formation_offsets("diamond", 3, 10.0, 0.0)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="spacing must be > 0"):
        formation_offsets("v", 3, 0.0, 0.0)
    with pytest.raises(ValueError, match="n must be >= 0"):
        formation_offsets("line", -1, 10.0, 0.0)
    with pytest.raises(ValueError, match="arm_angle"):
        formation_offsets("echelon", 3, 10.0, 0.0, arm_angle=np.pi)
    with pytest.raises(ValueError, match="heading"):
        formation_offsets("grid", 3, 10.0, float("nan"))


@pytest.mark.parametrize("shape", GENERATED)
def test_single_member_sits_on_the_reference_point(shape: str) -> None:
    slots = formation_offsets(shape, 1, 100.0, 1.0)
    assert slots.shape == (1, 2)
    assert_allclose(slots, [[0.0, 0.0]], atol=1e-9)
    assert formation_offsets(shape, 0, 100.0, 1.0).shape == (0, 2)


@pytest.mark.parametrize("shape", GENERATED)
def test_every_shape_keeps_the_spacing_for_1_to_50_members(shape: str) -> None:
    for n in range(1, 51):
        for heading in (0.0, 0.7, -2.0):
            slots = formation_offsets(shape, n, 37.5, heading)
            assert slots.shape == (n, 2)
            assert np.all(np.isfinite(slots))
            if n > 1:
                assert pdist(slots).min() >= 37.5 * 0.99, (shape, n, heading)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    arm=st.floats(0.05, np.pi - 0.05),
    n=st.integers(2, 30),
    spacing=st.floats(1.0, 500.0),
)
def test_v_and_echelon_keep_the_spacing_for_any_arm_angle(
    arm: float, n: int, spacing: float
) -> None:
    for shape in ("v", "echelon"):
        slots = formation_offsets(shape, n, spacing, 0.4, arm_angle=arm)
        assert pdist(slots).min() >= spacing * 0.99


def _properly_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    eps = 1e-6
    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return d1 * d2 < -eps and d3 * d4 < -eps


def test_assign_slots_is_a_minimum_total_distance_injection() -> None:
    positions = np.array([[0.0, 0.0], [10.0, 0.0]])
    slots = np.array([[11.0, 0.0], [50.0, 50.0], [1.0, 0.0]])
    assert assign_slots(positions, slots).tolist() == [2, 0]
    assert assign_slots(np.zeros((0, 2)), slots).shape == (0,)
    with pytest.raises(ValueError, match="at least as many slots"):
        assign_slots(slots, positions)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 25), extra=st.integers(0, 5))
def test_assigned_paths_never_cross(seed: int, n: int, extra: int) -> None:
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-1000, 1000, (n, 2))
    slots = rng.uniform(-1000, 1000, (n + extra, 2))
    chosen = assign_slots(positions, slots)
    assert len(set(chosen.tolist())) == n
    assert chosen.min() >= 0 and chosen.max() < n + extra
    targets = slots[chosen]
    for a in range(n):
        for b in range(a + 1, n):
            assert not _properly_cross(positions[a], targets[a], positions[b], targets[b])
