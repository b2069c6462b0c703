"""The mission's ``reclaim`` over a real Fleet and the life cycle (orchestrator/reclaim.py), no
sockets: a vehicle someone switched to LOITER is commanded back to GUIDED after ``after_s`` of
mission time, then is ``back`` for the life cycle; at most ``max_times``; never one that left
disarmed; an unnamed mode waits, said once; a refused command is reported."""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from typing import Any

from gcs_alliance.errors import CommandError
from gcs_alliance.fleet.lifecycle import Life
from gcs_alliance.mission.model import Reclaim
from gcs_alliance.orchestrator.lifecycle import Lives
from gcs_alliance.orchestrator.reclaim import Reclaimer, describe_reclaim
from tests.orchestrator.test_lives import GUIDED, RTL, FakeNet, _flying, _lives, _telemetry

LOITER = 5  # ArduCopter's custom mode
MODES = {"GUIDED": GUIDED, "LOITER": LOITER, "RTL": RTL}


class FakeCommands:
    """``net.commands.set_mode``: records the call; the vehicle's next heartbeat shows the mode
    (or the command is refused, when ``refuse`` is set)."""

    def __init__(self, net: FakeNet) -> None:
        self.net = net
        self.calls: list[tuple[int, str]] = []
        self.refuse = False

    async def set_mode(self, key: Any, mode: str) -> None:
        self.calls.append((key.sysid, mode))
        if self.refuse:
            raise CommandError(key.sysid, "MAV_CMD_DO_SET_MODE", "MAV_RESULT_DENIED")
        _telemetry(self.net, key, mode=MODES[mode])


def _rig(
    cfg: Reclaim, **lives_kw: Any
) -> tuple[FakeNet, Lives, Reclaimer, list[Any], list[Coroutine[Any, Any, None]]]:
    """A reclaimer over :func:`_lives` (``lives_kw``: its links, ids, labels), both flying."""
    net, lives, events, _ = _lives(**lives_kw)
    commands = FakeCommands(net)
    net.commands = commands  # type: ignore[attr-defined]
    tasks: list[Coroutine[Any, Any, None]] = []
    reclaimer = Reclaimer(lives, cfg, log=events.append, spawn=tasks.append)
    _flying(net, lives, 0.0)
    events.clear()
    return net, lives, reclaimer, events, tasks


def _run(tasks: list[Coroutine[Any, Any, None]]) -> None:
    async def all_of() -> None:
        async with asyncio.timeout(10):
            for t in tasks:
                await t

    asyncio.run(all_of())
    tasks.clear()


def _kinds(events: list[Any]) -> list[str]:
    return [e.kind for e in events]


def _said_at_two_ticks(
    reclaimer: Reclaimer, events: list[Any], tasks: list[Any], t: float
) -> list[tuple[str, str]]:
    """What the reclaimer says at mission times ``t`` and ``t + 1`` (the events before are
    cleared); it started no command."""
    events.clear()
    reclaimer.tick(t)
    reclaimer.tick(t + 1.0)
    assert tasks == []
    return [(e.kind, e.message) for e in events]


def test_a_vehicle_switched_to_loiter_is_taken_back_after_the_delay_once() -> None:
    net, lives, reclaimer, events, tasks = _rig(Reclaim(modes=("LOITER",), after_s=5.0))
    _telemetry(net, 2, mode=LOITER)  # another GCS: LOITER at mission time 3.2
    lives.on_status(1, 3.2)
    assert lives.states[1] is Life.LEFT and lives.left_at[1][0] == 3.2
    events.clear()
    reclaimer.tick(8.1)  # 4.9 s out: not yet, and nothing said
    assert events == [] and tasks == []
    reclaimer.tick(8.2)
    (e,) = events
    assert e.kind == "reclaim_started" and e.time == 8.2
    assert e.message == "vehicle 2: taking it back from LOITER after 5.0 s out (1 of 1)"
    assert e.data["sysid"] == 2 and e.data["times"] == 1
    reclaimer.tick(8.3)  # the command is in flight: not sent twice
    assert len(tasks) == 1
    _run(tasks)
    assert net.commands.calls == [(2, "GUIDED")]  # type: ignore[attr-defined]
    # its heartbeat shows GUIDED: back for the life cycle, which prepares it again
    lives.on_status(1, 8.4)
    assert lives.states[1] is Life.BACK
    # prepared and re-admitted by the loop, then switched away again: max_times (1) is spent
    lives.prepared.add(1)
    lives.admitted(1, 9.0)
    assert lives.states[1] is Life.IN_FORMATION
    _telemetry(net, 2, mode=LOITER)
    lives.on_status(1, 12.0)
    events.clear()
    for t in (20.0, 30.0, 40.0):
        reclaimer.tick(t)
    assert _kinds(events) == ["reclaim_refused"], events  # said once
    assert events[0].message == (
        "vehicle 2: not taken back: taken back 1 time(s) already (reclaim.max_times 1)"
    )
    assert tasks == [] and lives.states[1] is Life.LEFT


def test_one_that_left_disarmed_is_never_taken_back() -> None:
    net, lives, reclaimer, events, tasks = _rig(Reclaim(modes=("LOITER",), after_s=0.0))
    _telemetry(net, 2, mode=LOITER, armed=False)
    lives.on_status(1, 3.0)
    assert lives.states[1] is Life.LEFT
    _telemetry(net, 2, mode=LOITER)  # armed again in LOITER: still the same leave
    lives.on_status(1, 4.0)
    assert _said_at_two_ticks(reclaimer, events, tasks, 10.0) == [
        ("reclaim_refused", "vehicle 2: not taken back: it left disarmed")
    ]


def test_a_mode_not_named_waits_and_is_said_once_then_taken_when_it_is() -> None:
    net, lives, reclaimer, events, tasks = _rig(Reclaim(modes=("LOITER",), after_s=2.0))
    _telemetry(net, 2, mode=RTL)
    lives.on_status(1, 3.0)
    events.clear()
    for t in (4.0, 5.0, 6.0, 7.0):
        reclaimer.tick(t)
    assert [(e.kind, e.time) for e in events] == [("reclaim_waiting", 5.0)]
    assert "RTL, a failsafe mode reclaim.modes does not name (LOITER)" in events[0].message
    assert tasks == []
    # whoever has it hands it over to LOITER: taken back then
    _telemetry(net, 2, mode=LOITER)
    lives.on_status(1, 7.5)
    reclaimer.tick(8.0)
    assert _kinds(events)[-1] == "reclaim_started" and len(tasks) == 1
    tasks.pop().close()  # not run here


def test_a_refused_command_is_reported_and_counts() -> None:
    net, lives, reclaimer, events, tasks = _rig(Reclaim(modes=("LOITER",), max_times=2))
    net.commands.refuse = True  # type: ignore[attr-defined]
    _telemetry(net, 2, mode=LOITER)
    lives.on_status(1, 1.0)
    events.clear()
    reclaimer.tick(6.0)
    _run(tasks)
    assert _kinds(events) == ["reclaim_started", "reclaim_failed"]
    assert "GUIDED not reached: vehicle 2: MAV_CMD_DO_SET_MODE" in events[1].message
    assert lives.states[1] is Life.LEFT and reclaimer.taken == [0, 1]
    # the same leave is decided: no retry until it leaves again
    reclaimer.tick(20.0)
    assert len(tasks) == 0


def test_describe_says_what_is_on() -> None:
    assert "stays theirs" in describe_reclaim(None)
    line = describe_reclaim(Reclaim(modes=("LOITER", "RTL"), after_s=3, max_times=2))
    assert line == (
        "reclaim: a vehicle switched to LOITER, RTL (failsafe modes allowed: RTL) by someone "
        "else is taken back after 3 s of vehicle time, at most 2 time(s) each"
    )


def test_a_vehicle_the_operator_released_is_never_taken_back() -> None:
    """Our own map's per-vehicle RTL: released first, then RTL; the life cycle sees it leave
    like any mode change, and reclaim (RTL named) leaves it to the operator."""
    net, lives, reclaimer, events, tasks = _rig(Reclaim(modes=("RTL",), after_s=0.0))
    reclaimer.released[1] = True
    _telemetry(net, 2, mode=RTL)
    lives.on_status(1, 2.0)
    assert _said_at_two_ticks(reclaimer, events, tasks, 3.0) == [
        ("reclaim_refused", "vehicle 2: not taken back: the operator released it")
    ]
