"""Link health: a query on receive timestamps, with an injected clock."""

from __future__ import annotations

import pytest

from gcs_alliance.core.health import (
    TRANSITIONS,
    HealthPolicy,
    HealthTracker,
    LinkHealth,
    classify,
)

P = HealthPolicy(stale_after_s=3.0, lost_after_s=5.0)


@pytest.mark.parametrize(
    ("now", "hb", "tel", "expected"),
    [
        (10.0, 10.0, 10.0, LinkHealth.OK),
        (10.0, 9.0, 7.0, LinkHealth.OK),  # telemetry exactly 3 s old: still ok
        (10.0, 9.0, 6.99, LinkHealth.STALE),
        (10.0, 9.0, None, LinkHealth.STALE),
        (10.0, 5.0, 9.9, LinkHealth.OK),  # heartbeat exactly 5 s old: not lost yet
        (10.0, 4.99, 9.9, LinkHealth.LOST),
        (10.0, None, 9.9, LinkHealth.LOST),
        (10.0, None, None, LinkHealth.LOST),
    ],
)
def test_classify(now: float, hb: float | None, tel: float | None, expected: LinkHealth) -> None:
    assert classify(now, hb, tel, P) is expected


def test_configurable_thresholds() -> None:
    quick = HealthPolicy(stale_after_s=0.5, lost_after_s=1.0)
    assert classify(10.0, 9.5, 9.4, quick) is LinkHealth.STALE
    assert classify(10.0, 8.9, 9.9, quick) is LinkHealth.LOST
    with pytest.raises(ValueError):
        HealthPolicy(stale_after_s=0.0)


def test_tracker_reports_each_edge_once() -> None:
    tr = HealthTracker()
    timeline = [
        (LinkHealth.OK, "discovered"),
        (LinkHealth.OK, None),
        (LinkHealth.STALE, "telemetry stale"),
        (LinkHealth.OK, "telemetry resumed"),
        (LinkHealth.LOST, "lost"),
        (LinkHealth.LOST, None),
        (LinkHealth.STALE, "regained (telemetry stale)"),
        (LinkHealth.LOST, "lost"),
        (LinkHealth.OK, "regained"),
    ]
    for state, event in timeline:
        change = tr.update("v1", state)
        assert (change.event if change else None) == event
    assert tr.last("v1") is LinkHealth.OK
    assert tr.update("v2", LinkHealth.STALE).event == "discovered (telemetry stale)"  # type: ignore[union-attr]
    assert tr.update("v3", LinkHealth.LOST) is None


def test_every_pair_of_distinct_states_has_a_named_edge() -> None:
    states = list(LinkHealth)
    assert {(a, b) for a in states for b in states if a is not b} == set(TRANSITIONS)
