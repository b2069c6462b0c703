"""The vehicle life cycle (fleet/lifecycle.py): every edge from a table, and the chains
:func:`advance` follows."""

from __future__ import annotations

from dataclasses import replace

import pytest

from gcs_alliance.core.health import LinkHealth
from gcs_alliance.fleet.lifecycle import (
    Life,
    Reading,
    Transition,
    advance,
    is_out,
    leave_reason,
    next_state,
)

OK, STALE, LOST = LinkHealth.OK, LinkHealth.STALE, LinkHealth.LOST
#: a vehicle flying in the formation, all well
FLYING = Reading(OK, ready=True, mode="GUIDED", guided=True, armed=True, in_formation=True)
GROUND = Reading(OK, ready=False, mode="STABILIZE", guided=False, armed=False)

# (state, reading, expected next state or None, a word of the reason)
EDGES: list[tuple[Life, Reading, Life | None, str]] = [
    (Life.SEEN, GROUND, None, ""),
    (Life.SEEN, replace(GROUND, ready=True), Life.READY, "pre-arm"),
    (Life.SEEN, replace(GROUND, health=LOST), None, ""),  # never heard properly: stays seen
    (Life.READY, replace(GROUND, ready=True), None, ""),
    (Life.READY, replace(GROUND, ready=True, mode="GUIDED", guided=True), None, ""),  # unarmed
    (Life.READY, replace(FLYING, in_formation=False), Life.GUIDED, "armed"),
    (Life.GUIDED, replace(FLYING, in_formation=False), None, ""),
    (Life.GUIDED, FLYING, Life.IN_FORMATION, "control loop"),
    (Life.IN_FORMATION, FLYING, None, ""),
    (
        Life.IN_FORMATION,
        replace(FLYING, mode="RTL", guided=False),
        Life.LEFT,
        "mode changed to RTL",
    ),
    (Life.IN_FORMATION, replace(FLYING, mode="LAND", guided=False), Life.LEFT, "LAND"),
    (Life.IN_FORMATION, replace(FLYING, armed=False), Life.LEFT, "disarmed"),
    (Life.IN_FORMATION, replace(FLYING, landed_state=1), Life.LEFT, "landed"),
    (Life.IN_FORMATION, replace(FLYING, landed_state=4), Life.LEFT, "landing"),
    (Life.IN_FORMATION, replace(FLYING, landed_state=2), None, ""),  # in air
    (Life.IN_FORMATION, replace(FLYING, system_status=5), Life.LEFT, "failsafe"),
    (Life.IN_FORMATION, replace(FLYING, health=STALE), Life.STALE, "position"),
    (Life.IN_FORMATION, replace(FLYING, health=LOST), Life.LOST, "heartbeat"),
    (Life.IN_FORMATION, replace(FLYING, reboots=1), Life.REBOOTED, "clock"),
    (Life.LEFT, replace(FLYING, mode="RTL", guided=False), None, ""),
    (Life.LEFT, replace(FLYING, system_status=5), None, ""),  # guided, but in failsafe
    (Life.LEFT, FLYING, Life.BACK, "armed again"),
    (Life.LEFT, replace(FLYING, health=LOST), Life.LOST, "heartbeat"),
    (Life.STALE, replace(FLYING, health=STALE), None, ""),
    (Life.STALE, replace(FLYING, health=LOST), Life.LOST, ""),
    (Life.STALE, FLYING, Life.BACK, "link restored"),
    (Life.LOST, replace(FLYING, health=LOST), None, ""),
    (Life.LOST, replace(FLYING, health=STALE), None, ""),  # heartbeat, no telemetry yet
    (Life.LOST, replace(FLYING, mode="AUTO", guided=False), Life.BACK, "link restored"),
    (Life.REBOOTED, replace(GROUND, reboots=1), None, ""),  # booting, not ready
    (Life.REBOOTED, replace(GROUND, ready=True, reboots=1), Life.BACK, "reboot finished"),
    (Life.REBOOTED, replace(GROUND, reboots=2), None, ""),  # rebooted again: still rebooted
    (Life.BACK, replace(FLYING, in_formation=False, guided=False), None, ""),  # preparing
    (Life.BACK, replace(FLYING, in_formation=False, armed=False), None, ""),
    (Life.BACK, FLYING, Life.IN_FORMATION, "control loop"),
    (Life.BACK, replace(FLYING, reboots=1), Life.REBOOTED, ""),
]


@pytest.mark.parametrize(("state", "reading", "after", "why"), EDGES)
def test_one_edge(state: Life, reading: Reading, after: Life | None, why: str) -> None:
    seen = 0 if state is not Life.REBOOTED else 1
    edge = next_state(state, reading, seen)
    if after is None:
        assert edge is None, edge
    else:
        assert edge is not None and edge[0] is after, edge
        assert why in edge[1]


def test_every_state_has_an_edge_in_the_table_and_out_of_it() -> None:
    assert {e[0] for e in EDGES} == set(Life)
    assert {e[2] for e in EDGES if e[2] is not None} == set(Life) - {Life.SEEN}


def test_advance_from_seen_to_the_formation_in_order() -> None:
    path = advance(Life.SEEN, FLYING, 0)
    assert [t.after for t in path] == [Life.READY, Life.GUIDED, Life.IN_FORMATION]
    assert path[0] == Transition(Life.SEEN, Life.READY, "pre-arm checks pass")


def test_advance_a_short_stale_spell_comes_straight_back() -> None:
    path = advance(Life.STALE, FLYING, 0)
    assert [t.after for t in path] == [Life.BACK, Life.IN_FORMATION]


def test_advance_after_a_link_loss_in_a_failsafe_mode_waits_for_preparation() -> None:
    # the GCS-loss failsafe switched it to AUTO while we could not hear it; the loop had taken
    # it out (in_formation False): it is back, to be prepared, and stays out until re-admitted
    r = replace(FLYING, mode="AUTO", guided=False, in_formation=False)
    path = advance(Life.LOST, r, 0)
    assert [t.after for t in path] == [Life.BACK]
    assert is_out(Life.BACK)


def test_a_reboot_counts_once() -> None:
    r = replace(GROUND, reboots=1)
    assert [t.after for t in advance(Life.IN_FORMATION, r, 0)] == [Life.REBOOTED]
    # the count was taken: the next reading with the same count is no new reboot
    assert advance(Life.REBOOTED, r, 1) == []
    path = advance(Life.REBOOTED, replace(FLYING, reboots=1, in_formation=False), 1)
    assert [t.after for t in path] == [Life.BACK]


def test_a_vehicle_taken_out_waits_in_back_to_be_prepared() -> None:
    # rebooted while flying in the formation: out at once, back once ready, not re-admitted
    # in the same breath (it must be prepared again: guided, armed, airborne)
    path = advance(Life.IN_FORMATION, replace(FLYING, reboots=1), 0)
    assert [t.after for t in path] == [Life.REBOOTED, Life.BACK]
    # a short stale spell was never out: straight back in
    assert advance(Life.STALE, FLYING, 0)[-1].after is Life.IN_FORMATION


def test_no_reading_makes_advance_loop() -> None:
    # a vehicle that flaps between a reason to leave and none cannot chain left -> back -> ...
    for state in Life:
        for r in (FLYING, replace(FLYING, guided=False, mode="RTL"), GROUND):
            assert len(advance(state, r, 0)) <= 3


def test_leave_reasons_first_disarmed_then_landed_then_failsafe_then_mode() -> None:
    r = replace(FLYING, armed=False, landed_state=1, mode="LAND", guided=False)
    assert leave_reason(r) == "disarmed"
    assert leave_reason(replace(r, armed=True)) == "landed"
    assert leave_reason(FLYING) is None


def test_out_states() -> None:
    assert {s for s in Life if is_out(s)} == {Life.LEFT, Life.LOST, Life.REBOOTED, Life.BACK}
