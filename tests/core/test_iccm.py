"""ICCM leader election (docs/algorithm.md §7, paper eq. 13)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gcs_alliance.core.iccm import concentration, elect_leader

D_COMMU = 348.0
PAPER_V = np.array([(0, 0), (0, 100), (0, 200), (100, 0), (200, 0)], dtype=float)


def test_line_of_three_elects_the_middle() -> None:
    line = np.array([[0.0, 0.0], [0.0, 300.0], [0.0, 600.0]])
    # Ends: z = 1, g = 2 -> 1.5; middle: z = 2, g = 1 -> 3.
    assert_allclose(concentration(line, D_COMMU), [1.5, 3.0, 1.5])
    assert elect_leader(line, [7, 8, 9], D_COMMU) == 1
    # The order of the members does not matter.
    assert elect_leader(line[[2, 0, 1]], [9, 7, 8], D_COMMU) == 2


def test_paper_v_ties_on_w_and_the_most_central_lowest_sysid_wins() -> None:
    w = concentration(PAPER_V, D_COMMU)
    assert_allclose(w, [5.0] * 5)  # complete graph: z = 4, g = 1
    spread = np.linalg.norm(PAPER_V[:, None] - PAPER_V[None], axis=2).sum(axis=1)
    assert_allclose(spread[[1, 3]], 100 + 100 + np.hypot(100, 100) + np.hypot(100, 200))
    assert spread[1] == pytest.approx(spread[3], abs=1e-9)  # sysids 2 and 4 tie
    assert spread[0] == pytest.approx(600.0)
    assert elect_leader(PAPER_V, [1, 2, 3, 4, 5], D_COMMU) == 1  # sysid 2
    assert elect_leader(PAPER_V, [1, 9, 3, 4, 5], D_COMMU) == 3  # sysid 4 now lower


def test_sigmas_weigh_the_two_terms() -> None:
    line = np.array([[0.0, 0.0], [0.0, 300.0], [0.0, 600.0]])
    assert_allclose(concentration(line, D_COMMU, sigma_1=0.0, sigma_2=2.0), [1.0, 2.0, 1.0])
    assert_allclose(concentration(line, D_COMMU, sigma_1=2.0, sigma_2=0.0), [2.0, 4.0, 2.0])


def test_alliance_of_one_leads_itself() -> None:
    assert elect_leader([[5.0, 5.0]], [42], D_COMMU) == 0
    assert concentration([[5.0, 5.0]], D_COMMU).tolist() == [0.0]


def test_a_disconnected_member_never_leads() -> None:
    # A star of four plus a straggler far away: the straggler has the lowest sysid, but it
    # is cut off from the rest of its alliance.
    x = np.array([[0.0, 0.0], [0.0, 300.0], [300.0, 0.0], [0.0, -300.0], [5000.0, 0.0]])
    w = concentration(x, D_COMMU)
    assert w[4] == -np.inf
    # Inside the main part: centre z = 3, g = 1 -> 4; leaves z = 1, g = 2 -> 1.5.
    assert_allclose(w[:4], [4.0, 1.5, 1.5, 1.5])
    assert elect_leader(x, [5, 4, 3, 2, 1], D_COMMU) == 0


def test_split_alliance_of_equal_parts_still_elects() -> None:
    x = np.array([[0.0, 0.0], [0.0, 100.0], [9000.0, 0.0], [9000.0, 100.0]])
    assert np.all(np.isfinite(concentration(x, D_COMMU)))
    assert elect_leader(x, [4, 3, 2, 1], D_COMMU) == 3  # all tie; lowest sysid


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(ValueError, match="at least one member"):
        elect_leader(np.zeros((0, 2)), [], D_COMMU)
    with pytest.raises(ValueError, match="one entry per member"):
        elect_leader(PAPER_V, [1, 2], D_COMMU)


@settings(max_examples=80, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 30))
def test_leader_is_an_argmax_of_w(seed: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1200, (m, 2))
    ids = rng.permutation(np.arange(1, m + 1))
    w = concentration(x, D_COMMU)
    leader = elect_leader(x, ids, D_COMMU)
    assert 0 <= leader < m
    assert np.isfinite(w[leader])
    assert w[leader] >= w.max() - 1e-9
