"""The pure mission-protocol state machine: transitions, outcomes, and a property: whatever a
vehicle answers, an upload is DONE only after every item was asked for and ACCEPTED came."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_alliance.mission.items import Item
from gcs_alliance.missionproto import transaction as tr
from gcs_alliance.missionproto.transaction import (
    Ack,
    Count,
    ItemReceived,
    Op,
    Phase,
    Policy,
    Request,
    Timeout,
)

POLICY = Policy(timeout_s=0.5, retries=2)
TARGET = (3, 1)


def items(n: int, mission_type: int = 0) -> tuple[Item, ...]:
    return tuple(
        Item(k, 6, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 1000 * k, 2000 * k, 10.0, mission_type)
        for k in range(n)
    )


def run(tx: tr.Transaction, *events: tr.Event) -> tuple[tr.Transaction, list[str]]:
    sent: list[str] = []
    for e in events:
        tx, out = tr.step(tx, e, POLICY)
        sent += [m.name for m in out]
    return tx, sent


def test_upload_happy_path_sends_each_asked_item() -> None:
    tx, out = tr.start(Op.UPLOAD, TARGET, 0, items(3))
    assert [m.name for m in out] == ["MISSION_COUNT"] and out[0]["count"] == 3
    tx, sent = run(tx, Request(0, 0), Request(1, 0), Request(2, 0), Ack(0, 0))
    assert sent == ["MISSION_ITEM_INT"] * 3
    assert tx.ok and tx.progress == (3, 3) and tx.resends == 0


def test_upload_repeated_request_is_answered_again() -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(2))
    tx, sent = run(tx, Request(0, 0), Request(0, 0), Request(1, 0), Ack(0, 0))
    assert sent == ["MISSION_ITEM_INT"] * 3 and tx.ok and tx.out_of_order == 0


def test_timeouts_resend_then_fail_after_the_budget() -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(2))
    tx, sent = run(tx, Request(0, 0), Timeout(), Timeout())
    assert sent == ["MISSION_ITEM_INT"] * 3 and tx.resends == 2 and not tx.finished
    tx, sent = run(tx, Timeout())
    assert sent == [] and tx.phase is Phase.FAILED
    assert tx.error == (
        "no answer from the vehicle: waited for a MISSION_REQUEST or MISSION_ACK after item 0 "
        "of 2, 3 x 0.5 s"
    )


def test_progress_resets_the_retry_count() -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(3))
    tx, _ = run(tx, Timeout(), Timeout(), Request(0, 0), Timeout(), Timeout(), Request(1, 0))
    assert not tx.finished and tx.retries == 0 and tx.resends == 4


@pytest.mark.parametrize(
    ("events", "error"),
    [
        ((Request(0, 0), Request(7, 0)), "vehicle requested item 7 of a 3-item MISSION"),
        ((Request(0, 0), Ack(1, 0)), "vehicle refused item 0: MAV_MISSION_ERROR"),
        ((Ack(4, 0),), "vehicle refused the count: MAV_MISSION_NO_SPACE"),
        ((Request(0, 0), Request(1, 0), Ack(0, 0)), "vehicle acknowledged after 2 of 3 items"),
    ],
)
def test_upload_failures_name_the_cause(events: tuple[tr.Event, ...], error: str) -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(3))
    tx, _ = run(tx, *events)
    assert tx.phase is Phase.FAILED and error in tx.error


def test_out_of_range_request_cancels_the_upload() -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(3))
    tx, out = tr.step(tx, Request(3, 0), POLICY)
    assert [m.name for m in out] == ["MISSION_ACK"] and out[0]["type"] == 15  # CANCELLED


def test_wrong_mission_type_is_ignored_then_named_in_the_timeout() -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(3))
    epoch = tx.epoch
    tx, sent = run(tx, Request(0, 1), Ack(0, 1))
    assert sent == [] and tx.epoch == epoch  # ignored messages do not restart the timer
    assert tx.ignored_count("mission_type FENCE") == 2
    tx, _ = run(tx, Timeout(), Timeout(), Timeout())
    assert tx.phase is Phase.FAILED
    assert "ignored 2 with mission_type FENCE (expected mission_type MISSION)" in tx.error


def test_stale_ack_before_any_request_is_ignored() -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(2))
    tx, _ = run(tx, Ack(0, 0))
    assert not tx.finished and tx.ignored_count("MISSION_ACK before any request") == 1


def test_duplicate_ack_after_success_changes_nothing() -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(1))
    tx, _ = run(tx, Request(0, 0), Ack(0, 0))
    done = tx
    tx, sent = run(tx, Ack(0, 0), Ack(1, 0), Timeout())
    assert tx.ok and sent == [] and tx.items == done.items
    assert tx.ignored_count("after the end") == 2


def test_empty_upload_is_done_on_ack() -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 2, ())
    tx, _ = run(tx, Ack(0, 2))
    assert tx.ok


def test_live_lock_is_abandoned() -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(2))
    budget = tr.send_budget(2, POLICY)
    tx, sent = run(tx, *[Request(k % 2, 0) for k in range(budget + 1)])
    assert len(sent) == budget and tx.phase is Phase.FAILED
    assert "keeps asking for items out of order" in tx.error


def test_download_requests_in_order_and_acks_the_end() -> None:
    tx, out = tr.start(Op.DOWNLOAD, TARGET, 1)
    assert out[0].name == "MISSION_REQUEST_LIST" and out[0]["mission_type"] == 1
    its = items(2, 1)
    tx, sent = run(tx, Count(2, 1), Count(2, 1), ItemReceived(its[1]), ItemReceived(its[0]))
    assert sent == ["MISSION_REQUEST_INT", "MISSION_REQUEST_INT"]
    assert tx.ignored_count("repeated MISSION_COUNT") == 1
    assert tx.ignored_count("item out of order") == 1
    tx, sent = run(tx, ItemReceived(its[0]), ItemReceived(its[1]))
    assert sent == ["MISSION_ACK"] and tx.ok and tx.items == its
    assert tx.progress == (2, 2)


def test_download_refusal_and_empty() -> None:
    tx, _ = tr.start(Op.DOWNLOAD, TARGET, 0)
    failed, _ = run(tx, Count(3, 0), Ack(13, 0))
    assert failed.phase is Phase.FAILED and "MAV_MISSION_INVALID_SEQUENCE" in failed.error
    empty, sent = run(tx, Count(0, 0))
    assert empty.ok and empty.items == () and sent == ["MISSION_ACK"]


def test_clear() -> None:
    tx, out = tr.start(Op.CLEAR, TARGET, 0)
    assert out[0].name == "MISSION_CLEAR_ALL"
    assert run(tx, Ack(0, 0))[0].ok
    refused, _ = run(tx, Ack(14, 0))
    assert refused.error == "vehicle refused: MAV_MISSION_DENIED"


def test_start_checks_item_numbering() -> None:
    with pytest.raises(ValueError, match="seq"):
        tr.start(Op.UPLOAD, TARGET, 0, (items(2)[1],))


EVENTS = st.one_of(
    st.builds(Request, st.integers(-1, 6), st.sampled_from([0, 0, 0, 1])),
    st.builds(Ack, st.sampled_from([0, 0, 1, 13]), st.sampled_from([0, 0, 2])),
    st.builds(Count, st.integers(0, 5), st.just(0)),
    st.just(Timeout()),
)


@settings(max_examples=300, derandomize=True, deadline=None)
@given(st.integers(0, 5), st.lists(EVENTS, max_size=40))
def test_upload_done_only_when_complete(n: int, events: list[tr.Event]) -> None:
    tx, _ = tr.start(Op.UPLOAD, TARGET, 0, items(n))
    for e in events:
        tx, out = tr.step(tx, e, POLICY)
        for m in out:
            if m.name == "MISSION_ITEM_INT":
                assert 0 <= int(m["seq"]) < n  # never an item that does not exist
    if tx.ok:
        assert n == 0 or tx.asked == n - 1
        assert tx.result == 0
