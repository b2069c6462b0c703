"""The command retry cycle: an explicit state machine (CONTRIBUTING.md rule 4) and its async
driver.

A COMMAND_LONG/COMMAND_INT is sent, then we wait ``timeout_s`` for a COMMAND_ACK matched by
(link, sysid, compid, command). No answer: resend (COMMAND_LONG with ``confirmation`` + 1) until
``attempts`` transmissions were made (MAVSDK's 0.5 s x 3: the first send and two resends), then
fail with TIMEOUT. ``MAV_RESULT_IN_PROGRESS`` means the vehicle works on it: wait up to
``in_progress_timeout_s`` (3 s) for the final ack, without resending; each further IN_PROGRESS
extends the wait again. Any other result ends the cycle.

States and transitions (events ``Sent``, ``Ack(result)``, ``Timeout``)::

    SEND         --Sent-->                 WAIT_ACK
    WAIT_ACK     --Ack(IN_PROGRESS)-->     IN_PROGRESS
    WAIT_ACK     --Ack(other)-->           DONE(result)
    WAIT_ACK     --Timeout, attempts left--> SEND (attempt + 1)
    WAIT_ACK     --Timeout, none left-->   TIMED_OUT
    IN_PROGRESS  --Ack(IN_PROGRESS)-->     IN_PROGRESS (wait restarts)
    IN_PROGRESS  --Ack(other)-->           DONE(result)
    IN_PROGRESS  --Timeout-->              TIMED_OUT

:func:`step` is the whole machine (pure, no clock); :func:`run_command` drives it with a send
function, an inbox of ack results that the caller registered *before* the first send, and a
:data:`Timer` that the waits are timed by (``asyncio.timeout``; a test passes a virtual clock's
and steps time itself).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from contextlib import AbstractAsyncContextManager
from dataclasses import dataclass, replace
from enum import StrEnum

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.link.messages import OutMessage, with_confirmation

MAV_RESULT_ACCEPTED: int = mavlink.MAV_RESULT_ACCEPTED
MAV_RESULT_IN_PROGRESS: int = mavlink.MAV_RESULT_IN_PROGRESS

#: ``timer(seconds)``: an async context manager that raises TimeoutError out of its body once
#: that many seconds have passed on its clock (:func:`asyncio.timeout`: the event loop's)
Timer = Callable[[float], AbstractAsyncContextManager[object]]


class CommandPhase(StrEnum):
    SEND = "send"
    WAIT_ACK = "wait_ack"
    IN_PROGRESS = "in_progress"
    DONE = "done"
    TIMED_OUT = "timed_out"


@dataclass(frozen=True)
class RetryPolicy:
    timeout_s: float = 0.5
    attempts: int = 3
    in_progress_timeout_s: float = 3.0

    def __post_init__(self) -> None:
        if self.timeout_s <= 0 or self.in_progress_timeout_s <= 0:
            raise ValueError("command timeouts must be > 0")
        if self.attempts < 1:
            raise ValueError(f"attempts must be >= 1, got {self.attempts}")


@dataclass(frozen=True)
class Sent:
    pass


@dataclass(frozen=True)
class Ack:
    result: int


@dataclass(frozen=True)
class Timeout:
    pass


CommandEvent = Sent | Ack | Timeout


@dataclass(frozen=True)
class CommandState:
    """``attempt`` counts transmissions made or about to be made (1-based); ``wait_s`` is how
    long to wait in the waiting phases; ``result`` the final MAV_RESULT when DONE."""

    phase: CommandPhase
    attempt: int
    wait_s: float = 0.0
    result: int | None = None
    in_progress_acks: int = 0

    @property
    def finished(self) -> bool:
        return self.phase in (CommandPhase.DONE, CommandPhase.TIMED_OUT)


def start() -> CommandState:
    return CommandState(CommandPhase.SEND, attempt=1)


def step(state: CommandState, event: CommandEvent, policy: RetryPolicy) -> CommandState:
    """The next state after ``event``; raises ValueError for an event the state cannot take."""
    phase = state.phase
    if phase is CommandPhase.SEND and isinstance(event, Sent):
        return replace(state, phase=CommandPhase.WAIT_ACK, wait_s=policy.timeout_s)
    if phase in (CommandPhase.WAIT_ACK, CommandPhase.IN_PROGRESS):
        if isinstance(event, Ack):
            if event.result == MAV_RESULT_IN_PROGRESS:
                return replace(
                    state,
                    phase=CommandPhase.IN_PROGRESS,
                    wait_s=policy.in_progress_timeout_s,
                    in_progress_acks=state.in_progress_acks + 1,
                )
            return replace(state, phase=CommandPhase.DONE, result=event.result, wait_s=0.0)
        if isinstance(event, Timeout):
            if phase is CommandPhase.WAIT_ACK and state.attempt < policy.attempts:
                return replace(state, phase=CommandPhase.SEND, attempt=state.attempt + 1)
            return replace(state, phase=CommandPhase.TIMED_OUT, wait_s=0.0)
    raise ValueError(f"command in phase {phase.value} cannot take {type(event).__name__}")


async def run_command(
    send: Callable[[OutMessage], Awaitable[None]],
    acks: asyncio.Queue[int],
    message: OutMessage,
    policy: RetryPolicy,
    timer: Timer = asyncio.timeout,
) -> CommandState:
    """Drive the retry cycle to its end: DONE (with ``result``) or TIMED_OUT.

    ``acks`` receives the MAV_RESULT of every matching COMMAND_ACK; it must be registered
    with the dispatcher before this is called so an early ack is never lost. Each wait for an
    ack lasts ``state.wait_s`` on ``timer``'s clock.
    """
    state = start()
    while not state.finished:
        if state.phase is CommandPhase.SEND:
            await send(with_confirmation(message, state.attempt - 1))
            state = step(state, Sent(), policy)
            continue
        try:
            async with timer(state.wait_s):
                result = await acks.get()
        except TimeoutError:
            state = step(state, Timeout(), policy)
        else:
            state = step(state, Ack(result), policy)
    return state
