"""The mission protocol's client side as an explicit, pure state machine (CONTRIBUTING.md
rule 4; docs/mavlink.md, Missions). No I/O and no clock: :func:`start` and :func:`step` take
events and return the new state and the messages to send;
:mod:`gcs_alliance.missionproto.protocol` drives them over a Network.

Three operations, one machine (``Op``):

- **upload**: send MISSION_COUNT; answer each MISSION_REQUEST_INT / MISSION_REQUEST(seq) with
  MISSION_ITEM_INT(seq); done on MISSION_ACK(ACCEPTED) once every item was asked for.
- **download**: send MISSION_REQUEST_LIST; on MISSION_COUNT(n) ask each item with
  MISSION_REQUEST_INT in order; when all are in, send MISSION_ACK(ACCEPTED) and finish.
- **clear**: send MISSION_CLEAR_ALL; done on MISSION_ACK(ACCEPTED).

States and transitions (events ``Request``, ``Ack``, ``Count``, ``ItemReceived``, ``Timeout``)::

    upload   WAIT_REQUEST --Request(seq < count)-->       WAIT_REQUEST (send item seq)
             WAIT_REQUEST --Request(seq >= count)-->      FAILED "out of range" (send ACK CANCELLED)
             WAIT_REQUEST --Ack(ACCEPTED), all asked-->   DONE
             WAIT_REQUEST --Ack(ACCEPTED), n of m asked-> FAILED "acknowledged after n of m items"
             WAIT_REQUEST --Ack(other)-->                 FAILED "MAV_MISSION_..."
             WAIT_REQUEST --Request, send budget spent-->  FAILED "keeps asking out of order"
    download WAIT_COUNT   --Count(0)-->                   DONE (send ACK)
             WAIT_COUNT   --Count(n)-->                   WAIT_ITEM (request 0)
             WAIT_ITEM    --ItemReceived(expected)-->     WAIT_ITEM (request next) | DONE (send ACK)
             WAIT_*       --Ack(not ACCEPTED)-->          FAILED "MAV_MISSION_..."
    clear    WAIT_ACK     --Ack(ACCEPTED)-->              DONE;  --Ack(other)--> FAILED
    any wait --Timeout, retries left-->                   same state (resend the last message)
    any wait --Timeout, none left-->                      FAILED "no answer after ..."
    DONE / FAILED --anything-->                           unchanged (late duplicates ignored)

An answer with a different mission_type is ignored and counted (the timeout's message names
the mismatch). A repeated or out-of-order item in a download is ignored (we ask in order).
A MISSION_ACK(ACCEPTED) before the vehicle asked for any item of a non-empty upload is taken as
a stale duplicate of an earlier transaction's ACK: ignored and counted. ``epoch`` increases
whenever the per-message timer must restart (progress or a resend); ignored messages do not
restart it, so a vehicle that keeps sending the wrong thing still times out.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link import messages as msgs
from gcs_alliance.link.messages import OutMessage
from gcs_alliance.mission.items import Item, mission_type_name

MAV_MISSION_ACCEPTED = 0
MAV_MISSION_OPERATION_CANCELLED = 15


def mission_result_name(result: int) -> str:
    """``1`` -> ``MAV_MISSION_ERROR`` (``MAV_MISSION_RESULT_<n>`` if unknown)."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT_{result}"


class Op(StrEnum):
    UPLOAD = "upload"
    DOWNLOAD = "download"
    CLEAR = "clear"


class Phase(StrEnum):
    WAIT_REQUEST = "wait_request"  # upload: waiting for a MISSION_REQUEST(_INT) or the ACK
    WAIT_COUNT = "wait_count"  # download: waiting for MISSION_COUNT
    WAIT_ITEM = "wait_item"  # download: waiting for MISSION_ITEM_INT ``expected``
    WAIT_ACK = "wait_ack"  # clear: waiting for MISSION_ACK
    DONE = "done"
    FAILED = "failed"


def item_message(item: Item, target_system: int, target_component: int) -> OutMessage:
    """The MISSION_ITEM_INT that carries ``item`` to a vehicle."""
    return msgs.mission_item_int(
        target_system,
        item.seq,
        frame=item.frame,
        command=item.command,
        x=item.x,
        y=item.y,
        z=item.z,
        params=(item.param1, item.param2, item.param3, item.param4),
        current=item.current,
        autocontinue=item.autocontinue,
        mission_type=item.mission_type,
        target_component=target_component,
    )


@dataclass(frozen=True)
class Policy:
    """Per-message timeout and retries (MAVSDK: 0.5 s x 5): after a message goes unanswered
    ``timeout_s``, it is resent, at most ``retries`` times in a row, then the operation fails."""

    timeout_s: float = 0.5
    retries: int = 5

    def __post_init__(self) -> None:
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0, got {self.timeout_s}")
        if self.retries < 0:
            raise ValueError(f"retries must be >= 0, got {self.retries}")


# --- events ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Request:
    seq: int
    mission_type: int


@dataclass(frozen=True)
class Ack:
    result: int
    mission_type: int


@dataclass(frozen=True)
class Count:
    count: int
    mission_type: int


@dataclass(frozen=True)
class ItemReceived:
    item: Item


@dataclass(frozen=True)
class Timeout:
    pass


Event = Request | Ack | Count | ItemReceived | Timeout


# --- state -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Transaction:
    """One operation with one vehicle (``target`` = (sysid, compid)).

    ``items``: what is uploaded, or what has been downloaded so far. ``count``: the mission's
    length (download: once known). ``asked``: upload, the highest seq the vehicle asked for
    (-1 none). ``retries``: consecutive timeouts; ``resends`` in all; ``ignored``: messages
    ignored, by reason; ``error``: why it FAILED; ``item_sends``: item messages sent on
    request, ``out_of_order``: requests that were neither a repeat nor the next item.
    """

    op: Op
    mission_type: int
    target: tuple[int, int]
    phase: Phase
    items: tuple[Item, ...] = ()
    count: int = 0
    asked: int = -1
    last_sent: OutMessage | None = None
    retries: int = 0
    resends: int = 0
    epoch: int = 0
    ignored: tuple[tuple[str, int], ...] = field(default=())
    error: str = ""
    result: int | None = None
    item_sends: int = 0
    out_of_order: int = 0

    @property
    def finished(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)

    @property
    def ok(self) -> bool:
        return self.phase is Phase.DONE

    @property
    def progress(self) -> tuple[int, int]:
        """(items transferred, total) for a progress bar."""
        if self.op is Op.UPLOAD:
            done = self.count if self.ok else max(self.asked, 0)
            return done, self.count
        if self.op is Op.DOWNLOAD:
            return len(self.items), self.count
        return (1 if self.ok else 0), 1

    def ignored_count(self, reason: str) -> int:
        return dict(self.ignored).get(reason, 0)


Step = tuple[Transaction, tuple[OutMessage, ...]]


def _ignore(tx: Transaction, reason: str) -> Step:
    counts = dict(tx.ignored)
    counts[reason] = counts.get(reason, 0) + 1
    return replace(tx, ignored=tuple(sorted(counts.items()))), ()


def _send(tx: Transaction, message: OutMessage, **changes: Any) -> Step:
    tx = replace(tx, last_sent=message, retries=0, epoch=tx.epoch + 1, **changes)
    return tx, (message,)


def _fail(tx: Transaction, error: str, *out: OutMessage, result: int | None = None) -> Step:
    return replace(tx, phase=Phase.FAILED, error=error, result=result, epoch=tx.epoch + 1), out


def start(
    op: Op, target: tuple[int, int], mission_type: int = 0, items: tuple[Item, ...] = ()
) -> Step:
    """The first message of ``op``; ``items`` only for an upload (seq must be 0..n-1)."""
    sysid, compid = target
    if op is Op.UPLOAD:
        for k, it in enumerate(items):
            if it.seq != k or it.mission_type != mission_type:
                raise ValueError(f"item {k} has seq {it.seq}, mission_type {it.mission_type}")
        tx = Transaction(op, mission_type, target, Phase.WAIT_REQUEST, items, len(items))
        return _send(tx, msgs.mission_count(sysid, len(items), mission_type, compid))
    if op is Op.DOWNLOAD:
        tx = Transaction(op, mission_type, target, Phase.WAIT_COUNT)
        return _send(tx, msgs.mission_request_list(sysid, mission_type, compid))
    tx = Transaction(op, mission_type, target, Phase.WAIT_ACK)
    return _send(tx, msgs.mission_clear_all(sysid, mission_type, compid))


def step(tx: Transaction, event: Event, policy: Policy) -> Step:
    """The next state after ``event`` and the messages to send now."""
    if tx.finished:
        return _ignore(tx, "after the end") if not isinstance(event, Timeout) else (tx, ())
    if isinstance(event, Timeout):
        return _on_timeout(tx, policy)
    if not isinstance(event, ItemReceived) and event.mission_type != tx.mission_type:
        return _ignore(tx, f"mission_type {mission_type_name(event.mission_type)}")
    if isinstance(event, ItemReceived) and event.item.mission_type != tx.mission_type:
        return _ignore(tx, f"mission_type {mission_type_name(event.item.mission_type)}")
    if tx.op is Op.UPLOAD:
        return _upload(tx, event, policy)
    if tx.op is Op.DOWNLOAD:
        return _download(tx, event)
    if isinstance(event, Ack):
        if event.result == MAV_MISSION_ACCEPTED:
            return replace(tx, phase=Phase.DONE, result=event.result), ()
        return _fail(
            tx, f"vehicle refused: {mission_result_name(event.result)}", result=event.result
        )
    return _ignore(tx, type(event).__name__)


def send_budget(count: int, policy: Policy) -> int:
    """Item messages an upload may send before it is a live-lock (a vehicle that keeps asking
    for the wrong items): every item and the final ACK, each with its full retry budget."""
    return (count + 1) * (policy.retries + 1)


def _upload(tx: Transaction, event: Event, policy: Policy) -> Step:
    sysid, compid = tx.target
    if isinstance(event, Request) and tx.item_sends >= send_budget(tx.count, policy):
        return _fail(
            tx,
            f"vehicle keeps asking for items out of order ({tx.item_sends} item messages sent "
            f"for a {tx.count}-item {mission_type_name(tx.mission_type)}, last asked "
            f"{event.seq} after {tx.asked}); upload abandoned",
        )
    if isinstance(event, Request):
        if not 0 <= event.seq < tx.count:
            cancel = msgs.mission_ack(
                sysid, MAV_MISSION_OPERATION_CANCELLED, tx.mission_type, compid
            )
            return _fail(
                tx,
                f"vehicle requested item {event.seq} of a {tx.count}-item "
                f"{mission_type_name(tx.mission_type)} (out of range); upload cancelled",
                cancel,
            )
        item = item_message(tx.items[event.seq], sysid, compid)
        out_of_order = tx.out_of_order + (event.seq not in (tx.asked, tx.asked + 1))
        return _send(
            tx,
            item,
            asked=max(tx.asked, event.seq),
            item_sends=tx.item_sends + 1,
            out_of_order=out_of_order,
        )
    if isinstance(event, Ack):
        if event.result != MAV_MISSION_ACCEPTED:
            at = f"item {tx.asked}" if tx.asked >= 0 else "the count"
            did = (
                "cancelled the upload at"
                if event.result == MAV_MISSION_OPERATION_CANCELLED
                else "refused"
            )
            return _fail(
                tx, f"vehicle {did} {at}: {mission_result_name(event.result)}", result=event.result
            )
        if tx.count > 0 and tx.asked < 0:
            return _ignore(tx, "MISSION_ACK before any request")
        if tx.asked + 1 < tx.count:
            return _fail(
                tx,
                f"vehicle acknowledged after {tx.asked + 1} of {tx.count} items "
                "(the mission on it is incomplete)",
                result=event.result,
            )
        return replace(tx, phase=Phase.DONE, result=event.result, epoch=tx.epoch + 1), ()
    return _ignore(tx, type(event).__name__)


def _download(tx: Transaction, event: Event) -> Step:
    sysid, compid = tx.target
    if isinstance(event, Ack):
        if event.result == MAV_MISSION_ACCEPTED:
            return _ignore(tx, "MISSION_ACK during a download")
        return _fail(
            tx, f"vehicle refused: {mission_result_name(event.result)}", result=event.result
        )
    if isinstance(event, Count):
        if tx.phase is not Phase.WAIT_COUNT:
            return _ignore(tx, "repeated MISSION_COUNT")
        if event.count == 0:
            ack = msgs.mission_ack(sysid, MAV_MISSION_ACCEPTED, tx.mission_type, compid)
            return replace(tx, phase=Phase.DONE, count=0, epoch=tx.epoch + 1), (ack,)
        request = msgs.mission_request_int(sysid, 0, tx.mission_type, compid)
        return _send(tx, request, phase=Phase.WAIT_ITEM, count=event.count)
    if isinstance(event, ItemReceived) and tx.phase is Phase.WAIT_ITEM:
        if event.item.seq != len(tx.items):
            return _ignore(tx, "item out of order")
        items = (*tx.items, event.item)
        if len(items) == tx.count:
            ack = msgs.mission_ack(sysid, MAV_MISSION_ACCEPTED, tx.mission_type, compid)
            return replace(tx, phase=Phase.DONE, items=items, epoch=tx.epoch + 1), (ack,)
        request = msgs.mission_request_int(sysid, len(items), tx.mission_type, compid)
        return _send(tx, request, items=items)
    return _ignore(tx, type(event).__name__)


def _waiting_for(tx: Transaction) -> str:
    if tx.phase is Phase.WAIT_REQUEST:
        if tx.asked < 0:
            return "the first MISSION_REQUEST (after MISSION_COUNT)"
        return f"a MISSION_REQUEST or MISSION_ACK after item {tx.asked} of {tx.count}"
    if tx.phase is Phase.WAIT_COUNT:
        return "MISSION_COUNT"
    if tx.phase is Phase.WAIT_ITEM:
        return f"item {len(tx.items)} of {tx.count}"
    return "MISSION_ACK"


def _on_timeout(tx: Transaction, policy: Policy) -> Step:
    if tx.retries >= policy.retries or tx.last_sent is None:
        sent = tx.retries + 1
        why = (
            f"no answer from the vehicle: waited for {_waiting_for(tx)}, "
            f"{sent} x {policy.timeout_s:g} s"
        )
        mismatched = [(r, n) for r, n in tx.ignored if r.startswith("mission_type")]
        if mismatched:
            got = ", ".join(f"{n} with {r}" for r, n in mismatched)
            why += f"; ignored {got} (expected mission_type {mission_type_name(tx.mission_type)})"
        return _fail(tx, why)
    resend = tx.last_sent
    tx = replace(tx, retries=tx.retries + 1, resends=tx.resends + 1, epoch=tx.epoch + 1)
    return tx, (resend,)
