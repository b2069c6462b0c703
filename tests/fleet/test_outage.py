"""The outage watch (fleet/outage.py), pure: a group gone quiet together is an outage, one
vehicle gone quiet is not; the end, the members heard again, the bound, the two clocks."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_alliance.fleet.outage import OutagePolicy, OutageWatch

NAN = float("nan")


def _watch(n: int = 4, **policy: float) -> OutageWatch:
    groups = {"link 0": np.arange(n, dtype=np.intp), "link 1": np.array([n], dtype=np.intp)}
    return OutageWatch(groups, n + 1, OutagePolicy(**policy))  # type: ignore[arg-type]


def _look(w: OutageWatch, now: float, heard: list[float], fleet_t: float = 10.0) -> list[str]:
    h = np.asarray(heard, dtype=float)
    samples = np.full_like(h, fleet_t)  # the vehicle clock says nothing: wall time decides
    return [f"{c.kind} {c.group} {list(c.rows)}" for c in w.update(now, fleet_t, h, h, samples)]


def test_a_group_gone_quiet_together_is_an_outage_until_heard_again() -> None:
    w = _watch()
    assert list(w.groups) == ["link 0"]  # a group of one is never an outage
    heard = [100.0, 100.2, 99.9, 100.1, 103.0]  # link 1's vehicle still talks
    assert _look(w, 101.0, heard) == []  # quiet 0.8 s < 1.5 s
    assert _look(w, 102.0, heard) == ["start link 0 [0, 1, 2, 3]"]
    assert w.covered.tolist() == [True, True, True, True, False]
    assert _look(w, 105.0, heard) == []  # still on
    assert w.active == ["link 0"]
    # vehicle 2 is heard again: the outage is over, the others stay covered until heard
    heard[2] = 105.5
    assert _look(w, 105.6, heard) == ["end link 0 [0, 1, 2, 3]"]
    assert w.covered.tolist() == [True, True, False, True, False]
    heard[0] = heard[1] = 105.7
    assert _look(w, 105.8, heard) == []
    assert w.covered.tolist() == [False, False, False, True, False]
    # vehicle 3 never comes back: left to the loss rule rejoin_s (2 s) after the end
    assert _look(w, 107.5, heard) == [] and w.covered[3]
    assert _look(w, 107.7, heard) == [] and not w.covered.any()
    assert w.active == []


def test_one_vehicle_gone_quiet_while_the_others_talk_is_no_outage() -> None:
    w = _watch()
    heard = [100.0, 105.0, 105.0, 105.0, 105.0]
    assert _look(w, 105.1, heard) == [] and not w.covered.any()
    # vehicle 0 went quiet 3 s before the rest: the outage is theirs, not its
    heard = [100.0, 103.0, 103.2, 103.1, 108.0]
    assert _look(w, 105.0, heard) == ["start link 0 [1, 2, 3]"]
    assert w.covered.tolist() == [False, True, True, True, False]


def test_nine_of_ten_quiet_together_is_an_outage_eight_is_not() -> None:
    rows = np.arange(10, dtype=np.intp)
    for talking, outage in ((1, True), (2, False)):
        w = OutageWatch({"link 0": rows}, 10)
        heard = np.full(10, 100.0)
        heard[:talking] = 103.0  # still heard
        samples = np.zeros(10)
        changes = w.update(103.0, 0.0, heard, heard, samples)
        assert [c.kind for c in changes] == (["start"] if outage else []), talking
        assert w.covered.tolist() == [i >= talking and outage for i in range(10)]


def test_an_outage_longer_than_the_bound_loses_its_members() -> None:
    w = _watch(lost_after_s=10.0)
    heard = [100.0, 100.0, 100.0, 100.0, 200.0]
    assert _look(w, 102.0, heard) == ["start link 0 [0, 1, 2, 3]"]
    assert _look(w, 109.9, heard) == []
    assert _look(w, 110.1, heard) == ["lost link 0 [0, 1, 2, 3]"]
    assert not w.covered.any()
    # and no new outage on the same silence: they are lost now, by the normal rule
    assert _look(w, 111.0, heard) == [] and not w.covered.any()
    # until the group is heard again and goes quiet again
    heard[:4] = [120.0] * 4
    assert _look(w, 120.1, heard) == []
    assert _look(w, 122.0, heard) == ["start link 0 [0, 1, 2, 3]"]


def test_the_vehicle_clock_sees_a_quiet_link_first_against_a_fast_simulator() -> None:
    """At 20x, 3 s of vehicle time are 0.15 s of wall: the fleet's clock (other links) says the
    group is quiet long before the receive times do."""
    w = _watch()
    h = np.array([100.0, 100.0, 100.0, 100.0, 100.1])
    samples = np.array([50.0, 50.0, 49.9, 50.0, 52.0])
    assert w.update(100.1, 52.0, h, h, samples) == []  # 2 s behind: jitter at 20x, not yet
    changes = w.update(100.1, 53.0, h, h, samples)
    assert [c.kind for c in changes] == ["start"] and changes[0].duration_s == pytest.approx(3.0)
    # lost after 30 s of vehicle time although 0.5 s of wall went by
    assert [c.kind for c in w.update(100.6, 80.1, h, h, samples)] == ["lost"]


def test_a_member_needs_both_a_heartbeat_and_a_position_to_be_back() -> None:
    w = _watch()
    any_ = np.array([100.0, 100.0, 100.0, 100.0, 200.0])
    samples = np.full(5, 10.0)
    assert [c.kind for c in w.update(102.0, 10.0, any_, any_, samples)] == ["start"]
    any_[:4] = 103.0  # a frame from each (their positions)
    both = np.array([103.0, 103.0, 103.0, 100.0, 200.0])  # 3's heartbeat not yet
    assert [c.kind for c in w.update(103.1, 10.0, any_, both, samples)] == ["end"]
    assert w.covered.tolist() == [False, False, False, True, False]


def test_policy_values_are_checked() -> None:
    with pytest.raises(ValueError, match="quiet_s"):
        OutagePolicy(quiet_s=0.0)
    with pytest.raises(ValueError, match="min_vehicles"):
        OutagePolicy(min_vehicles=1)
    with pytest.raises(ValueError, match="share"):
        OutagePolicy(share=0.5)
    w = OutageWatch({"g": np.array([0, 1])}, 2)
    never = np.array([NAN, NAN])
    assert w.update(100.0, 0.0, never, never, never) == []  # never heard: nothing to say


def _two_links() -> OutageWatch:
    """Two links of two vehicles each, and the group of all of them (orchestrator/lifecycle.py
    adds it when the fleet is on several links)."""
    groups = {
        "link 0": np.array([0, 1], dtype=np.intp),
        "link 1": np.array([2, 3], dtype=np.intp),
        "all links": np.arange(4, dtype=np.intp),
    }
    return OutageWatch(groups, 4)


def test_every_link_quiet_together_is_one_outage_per_link_not_one_more_for_all() -> None:
    """Before, one silence of the whole fleet on two links was three outages: each link's and
    "all links" again, each vehicle in two of them, every start, end and loss logged twice."""
    w = _two_links()
    heard = [100.0, 100.1, 100.0, 100.2]
    assert _look(w, 102.0, heard) == ["start link 0 [0, 1]", "start link 1 [2, 3]"]
    assert w.covered.all()
    assert _look(w, 103.0, heard) == []
    heard = [103.5] * 4
    assert _look(w, 103.6, heard) == ["end link 0 [0, 1]", "end link 1 [2, 3]"]
    assert not w.covered.any() and w.active == []


def test_a_second_link_going_quiet_later_is_its_own_outage_once() -> None:
    """Link 0 in an outage, link 1 quiet 1.9 s later (beyond the 1 s window): link 1's outage,
    not one of "all links" with link 1's vehicles in it besides (before: "start all links
    [2, 3]" too, and its end and loss as well)."""
    w = _two_links()
    heard = [100.0, 100.0, 101.9, 101.9]
    assert _look(w, 102.0, heard) == ["start link 0 [0, 1]"]
    assert _look(w, 103.5, heard) == ["start link 1 [2, 3]"]
    assert _look(w, 104.0, heard) == []
    assert w.covered.all()
    assert _look(w, 131.0, heard) == ["lost link 0 [0, 1]"]
    assert _look(w, 133.0, heard) == ["lost link 1 [2, 3]"]
    assert _look(w, 134.0, heard) == [] and not w.covered.any()


def test_the_members_not_heard_again_start_no_second_outage_on_the_same_silence() -> None:
    """An outage of ten ends with one heard again; the nine others are left to the loss rule
    ``rejoin_s`` later. Their silence is the one the outage reported: before, the next look
    started a second outage on it (nine of ten quiet together)."""
    w = OutageWatch({"link 0": np.arange(10, dtype=np.intp)}, 10)
    heard = np.full(10, 100.0)
    samples = np.full(10, 10.0)

    def look(now: float) -> list[str]:
        return [c.kind for c in w.update(now, 10.0, heard, heard, samples)]

    assert look(102.0) == ["start"]
    heard[0] = 103.0
    assert look(103.1) == ["end"]
    for now in (104.0, 105.0, 105.2, 106.0, 107.0):
        heard[0] = now  # vehicle 0 talks on
        assert look(now + 0.05) == [], now
    assert not w.covered.any()
    # the nine heard again, then quiet together again: that is a new outage
    heard[:] = 108.0
    assert look(108.1) == []
    assert look(110.0) == ["start"]
