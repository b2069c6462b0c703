"""The command retry cycle: the pure machine, its driver and the network's commands over an
in-memory transport (no sockets), timed by a virtual clock the tests step (no wall delays)."""

from __future__ import annotations

import asyncio
import struct
from collections.abc import AsyncIterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.errors import CommandError
from gcs_alliance.link import Network, NetworkConfig
from gcs_alliance.link import messages as msgs
from gcs_alliance.link.commands import (
    Ack,
    CommandPhase,
    CommandState,
    RetryPolicy,
    Sent,
    Timeout,
    run_command,
    start,
    step,
)
from gcs_alliance.link.messages import OutMessage
from gcs_alliance.link.urls import LinkUrl, parse_url
from tests.link.memory import MemoryTransport, ScriptedVehicle
from tests.link.virtual_clock import VirtualClock

ARM, TAKEOFF, LAND, SET_MODE, SET_MESSAGE_INTERVAL = (
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
    mavlink.MAV_CMD_NAV_TAKEOFF,
    mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_DO_SET_MODE,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
)
POLICY = RetryPolicy(timeout_s=0.5, attempts=3, in_progress_timeout_s=3.0)
ACCEPTED, DENIED, IN_PROGRESS = (
    mavlink.MAV_RESULT_ACCEPTED,
    mavlink.MAV_RESULT_DENIED,
    mavlink.MAV_RESULT_IN_PROGRESS,
)


def run_events(*events: Sent | Ack | Timeout) -> CommandState:
    s = start()
    for e in events:
        s = step(s, e, POLICY)
    return s


def test_accepted_first_time() -> None:
    s = run_events(Sent(), Ack(ACCEPTED))
    assert (s.phase, s.attempt, s.result) == (CommandPhase.DONE, 1, ACCEPTED)
    assert s.finished


def test_timeouts_resend_until_attempts_are_spent() -> None:
    s = run_events(Sent(), Timeout())
    assert (s.phase, s.attempt) == (CommandPhase.SEND, 2)
    s = run_events(Sent(), Timeout(), Sent(), Timeout(), Sent())
    assert (s.phase, s.attempt, s.wait_s) == (CommandPhase.WAIT_ACK, 3, 0.5)
    s = step(s, Timeout(), POLICY)
    assert (s.phase, s.attempt, s.result) == (CommandPhase.TIMED_OUT, 3, None)


def test_in_progress_extends_the_wait_without_resending() -> None:
    s = run_events(Sent(), Ack(IN_PROGRESS))
    assert (s.phase, s.wait_s, s.attempt) == (CommandPhase.IN_PROGRESS, 3.0, 1)
    s = step(s, Ack(IN_PROGRESS), POLICY)
    assert (s.phase, s.in_progress_acks) == (CommandPhase.IN_PROGRESS, 2)
    assert step(s, Ack(ACCEPTED), POLICY).result == ACCEPTED
    assert step(s, Timeout(), POLICY).phase is CommandPhase.TIMED_OUT


def test_refusal_ends_the_cycle_with_its_result() -> None:
    s = run_events(Sent(), Timeout(), Sent(), Ack(DENIED))
    assert (s.phase, s.attempt, s.result) == (CommandPhase.DONE, 2, DENIED)


@pytest.mark.parametrize(
    ("state", "event"),
    [
        (start(), Ack(ACCEPTED)),
        (start(), Timeout()),
        (run_events(Sent()), Sent()),
        (run_events(Sent(), Ack(ACCEPTED)), Ack(ACCEPTED)),
        (run_events(Sent(), Ack(ACCEPTED)), Timeout()),
    ],
)
def test_impossible_events_are_rejected(state: CommandState, event: Sent | Ack | Timeout) -> None:
    with pytest.raises(ValueError, match="cannot take"):
        step(state, event, POLICY)


def test_policy_validation() -> None:
    with pytest.raises(ValueError):
        RetryPolicy(attempts=0)
    with pytest.raises(ValueError):
        RetryPolicy(timeout_s=0)


async def test_run_command_waits_on_the_clock_it_is_given() -> None:
    """The driver alone: silence resends after the timeout; each IN_PROGRESS restarts the
    long wait (4 s after the first one it still waits, the limit being 3 s per ack)."""
    clock = VirtualClock()
    sent: list[OutMessage] = []
    acks: asyncio.Queue[int] = asyncio.Queue()

    async def send(m: OutMessage) -> None:
        sent.append(m)

    message = msgs.command_long(1, ARM, (1.0,))
    task = asyncio.create_task(run_command(send, acks, message, POLICY, clock.timeout))
    await clock.waiting(0.5)
    clock.advance(0.5)  # no answer: resent
    await clock.waiting(0.5)
    acks.put_nowait(IN_PROGRESS)
    await clock.waiting(3.0)
    clock.advance(2.0)
    acks.put_nowait(IN_PROGRESS)
    await clock.waiting(3.0)
    clock.advance(2.0)
    acks.put_nowait(ACCEPTED)
    state = await task
    assert (state.phase, state.attempt, state.result) == (CommandPhase.DONE, 2, ACCEPTED)
    assert state.in_progress_acks == 2 and [m["confirmation"] for m in sent] == [0, 1]


# --- the network's commands over an in-memory transport ----------------------------------


FAST = NetworkConfig(
    command_timeout_s=0.05,
    command_attempts=3,
    command_in_progress_timeout_s=0.3,
    request_telemetry=False,
    mode_timeout_s=0.5,
)
WAIT, IN_PROGRESS_WAIT = FAST.command_timeout_s, FAST.command_in_progress_timeout_s

RigT = tuple[Network, ScriptedVehicle, VirtualClock]


class Rig:
    def __init__(self) -> None:
        self.transports: list[MemoryTransport] = []

    def factory(self, url: LinkUrl, sink: object) -> MemoryTransport:
        t = MemoryTransport(url, sink)  # type: ignore[arg-type]
        self.transports.append(t)
        return t


@pytest.fixture
async def rig() -> AsyncIterator[RigT]:
    r = Rig()
    clock = VirtualClock()
    async with asyncio.timeout(20):
        net = Network(FAST, command_timer=clock.timeout, transport_factory=r.factory)
        async with net:
            await net.add_link(parse_url("udpout:127.0.0.1:9"))
            vehicle = ScriptedVehicle(r.transports[0], sysid=3)
            vehicle.heartbeat()
            await net.wait_vehicle(3, timeout=1.0)
            yield net, vehicle, clock


async def test_command_accepted(rig: RigT) -> None:
    net, veh, _ = rig
    assert await net.commands.command(3, ARM, 1.0) == ACCEPTED
    assert len(veh.commands) == 1 and veh.commands[0].confirmation == 0
    assert net.commands.stats["accepted"] == 1


async def test_command_retried_after_silence(rig: RigT) -> None:
    net, veh, clock = rig
    veh.script[ARM] = [None, None, ACCEPTED]
    task = asyncio.create_task(net.commands.command(3, ARM, 1.0))
    for _ in range(2):  # unanswered: the timeout passes, the command is resent
        await clock.waiting(WAIT)
        clock.advance(WAIT)
    assert await task == ACCEPTED
    assert [c.confirmation for c in veh.commands] == [0, 1, 2]
    assert net.commands.stats["transmissions"] == 3


async def test_command_timeout_names_vehicle_and_command(rig: RigT) -> None:
    net, veh, clock = rig
    veh.script[LAND] = [None]
    task = asyncio.create_task(net.commands.land(3))
    for _ in range(3):
        await clock.waiting(WAIT)
        clock.advance(WAIT)
    with pytest.raises(CommandError) as info:
        await task
    e = info.value
    assert (e.sysid, e.command, e.result) == (3, "MAV_CMD_NAV_LAND", "TIMEOUT")
    assert len(veh.commands) == 3
    assert str(e) == "vehicle 3: MAV_CMD_NAV_LAND: no answer (no COMMAND_ACK after 3 tries)"


async def test_refusal_raises_with_the_mav_result(rig: RigT) -> None:
    net, veh, _ = rig
    veh.script[ARM] = [mavlink.MAV_RESULT_TEMPORARILY_REJECTED]
    with pytest.raises(CommandError) as info:
        await net.commands.command(3, ARM, 1.0)
    assert (info.value.sysid, info.value.command, info.value.result) == (
        3,
        "MAV_CMD_COMPONENT_ARM_DISARM",
        "MAV_RESULT_TEMPORARILY_REJECTED",
    )
    assert len(veh.commands) == 1  # a refusal is an answer: no retry
    # accepted as the caller allows
    assert await net.commands.command(3, ARM, 1.0, accept=(1,)) == 1


async def test_in_progress_then_accepted(rig: RigT) -> None:
    net, veh, clock = rig
    veh.script[TAKEOFF] = [IN_PROGRESS]
    task = asyncio.create_task(net.commands.command(3, TAKEOFF, p7=10.0))
    await clock.waiting(IN_PROGRESS_WAIT)  # IN_PROGRESS came: the long wait, no resend
    clock.advance(0.15)  # > the 0.05 s command timeout, < the 0.3 s in-progress timeout
    veh.transport.inject(
        veh.frame(mavlink.MAVLink_command_ack_message(TAKEOFF, ACCEPTED, 0, 0, 255, 190))
    )
    assert await task == ACCEPTED
    assert len(veh.commands) == 1


async def test_in_progress_without_final_ack_times_out(rig: RigT) -> None:
    net, veh, clock = rig
    veh.script[TAKEOFF] = [IN_PROGRESS]
    task = asyncio.create_task(net.commands.command(3, TAKEOFF))
    await clock.waiting(IN_PROGRESS_WAIT)
    clock.advance(IN_PROGRESS_WAIT)
    with pytest.raises(
        CommandError, match=r"no answer \(IN_PROGRESS, then no final COMMAND_ACK after 1 try\)"
    ):
        await task
    assert len(veh.commands) == 1


async def test_ack_for_another_gcs_or_command_is_ignored(rig: RigT) -> None:
    net, veh, clock = rig
    veh.script[ARM] = [None, ACCEPTED]
    other_gcs = veh.frame(mavlink.MAVLink_command_ack_message(ARM, DENIED, 0, 0, 200, 190))
    other_cmd = veh.frame(mavlink.MAVLink_command_ack_message(LAND, DENIED, 0, 0, 255, 190))
    task = asyncio.create_task(net.commands.command(3, ARM, 1.0))
    await clock.waiting(WAIT)  # the first send, unanswered
    veh.transport.inject(other_gcs + other_cmd)  # neither is an answer to it
    clock.advance(WAIT)
    assert await task == ACCEPTED
    assert len(veh.commands) == 2


async def test_acks_naming_another_component_or_system_never_complete_ours(rig: RigT) -> None:
    """Another ground station beside us (QGC 255/191 here, MAVProxy 255/230, a GCS of another
    sysid) sends the same command; the vehicle's acks to it (MAVLink 2 targets naming it)
    reach our link too (a shared port, a --forward relay). None of them is our answer."""
    net, veh, clock = rig
    veh.script[ARM] = [None, None]  # the vehicle never answers us itself
    forged = [
        veh.frame(mavlink.MAVLink_command_ack_message(ARM, DENIED, 0, 0, 255, 191)),
        veh.frame(mavlink.MAVLink_command_ack_message(ARM, DENIED, 0, 0, 255, 230)),
        veh.frame(mavlink.MAVLink_command_ack_message(ARM, DENIED, 0, 0, 0, 230)),
        veh.frame(mavlink.MAVLink_command_ack_message(ARM, DENIED, 0, 0, 200, 190)),
        veh.frame(mavlink.MAVLink_command_ack_message(ARM, DENIED, 0, 0, 200, 0)),
    ]
    async with asyncio.timeout(20):
        task = asyncio.create_task(net.commands.command(3, ARM, 1.0))
        await clock.waiting(WAIT)  # the first send, unanswered
        veh.transport.inject(b"".join(forged))  # one of them taken: the command were DENIED
        # ours (255/190) completes it, on the second try
        clock.advance(WAIT)
        await clock.waiting(WAIT)
        veh.transport.inject(
            veh.frame(mavlink.MAVLink_command_ack_message(ARM, ACCEPTED, 0, 0, 255, 190))
        )
        assert await task == ACCEPTED
    assert len(veh.commands) == 2 and net.commands.stats["refused"] == 0


@pytest.mark.parametrize(
    ("system", "component"), [(0, 0), (255, 0), (0, 190)], ids=["v1-or-broadcast", "sys", "comp"]
)
async def test_an_ack_with_zero_targets_is_ours(rig: RigT, system: int, component: int) -> None:
    """MAVLink 1 acks carry no targets (they read 0); a target left 0 names anyone."""
    net, veh, clock = rig
    veh.script[ARM] = [None]
    async with asyncio.timeout(20):
        task = asyncio.create_task(net.commands.command(3, ARM, 1.0, accept=(DENIED,)))
        await clock.waiting(WAIT)
        veh.transport.inject(
            veh.frame(mavlink.MAVLink_command_ack_message(ARM, DENIED, 0, 0, system, component))
        )
        assert await task == DENIED


def _mavlink1_ack(veh: ScriptedVehicle, command: int, result: int) -> bytes:
    """A COMMAND_ACK as a MAVLink 1 autopilot sends it: the 3 bytes of its base fields and
    none of the extensions (pymavlink's own v1 packing would keep them)."""
    msg = mavlink.MAVLink_command_ack_message(command, result, 0, 0, 0, 0)
    full = msg.pack(veh.mav, force_mavlink1=True)
    body = bytes([0xFE, 3]) + full[2:6] + full[6:9]
    crc = mavlink.x25crc(body[1:])
    crc.accumulate(bytes([msg.crc_extra]))
    return body + struct.pack("<H", crc.crc)


async def test_a_mavlink1_ack_has_no_targets_and_is_ours(rig: RigT) -> None:
    """A MAVLink 1 COMMAND_ACK carries no target fields (they decode as 0): it is matched by
    (link, sysid, compid, command) alone."""
    net, veh, clock = rig
    veh.script[ARM] = [None]
    async with asyncio.timeout(20):
        task = asyncio.create_task(net.commands.command(3, ARM, 1.0))
        await clock.waiting(WAIT)
        veh.transport.inject(_mavlink1_ack(veh, ARM, ACCEPTED))
        assert await task == ACCEPTED


async def test_concurrent_commands_to_one_vehicle(rig: RigT) -> None:
    net, veh, _ = rig
    results = await asyncio.gather(
        net.commands.command(3, ARM, 1.0),
        net.commands.command(3, SET_MESSAGE_INTERVAL, 32, 100000),
        net.commands.command(3, ARM, 1.0),
    )
    assert results == [ACCEPTED] * 3
    assert [c.command for c in veh.commands].count(ARM) == 2


async def test_set_mode_waits_for_the_heartbeat(rig: RigT) -> None:
    net, veh, _ = rig

    def answer_with_heartbeat(m: object) -> None:
        assert on_send is not None
        on_send(m)
        if getattr(m, "command", None) == SET_MODE:
            asyncio.get_running_loop().call_soon(veh.heartbeat, 1, int(m.param2))  # type: ignore[attr-defined]

    on_send = veh.transport.on_send
    assert on_send is not None
    veh.transport.on_send = answer_with_heartbeat
    await net.commands.set_mode(3, "guided")
    assert net.fleet.get(3).mode == "GUIDED"


async def test_a_mode_or_arm_change_shown_by_the_heartbeat_answers_an_unacked_command(
    rig: RigT,
) -> None:
    """All acks lost (30 % loss each way on a busy machine): the vehicle acted on the first
    copy, its heartbeat shows it, and that ends the command (no resend, not a timeout)."""
    net, veh, clock = rig
    veh.script[SET_MODE] = [None]
    veh.script[ARM] = [None]
    on_send = veh.transport.on_send
    assert on_send is not None

    def act_without_ack(m: object) -> None:
        on_send(m)
        command = getattr(m, "command", None)
        if command == SET_MODE:  # GUIDED (4), disarmed
            asyncio.get_running_loop().call_soon(veh.heartbeat, 1, int(m.param2))  # type: ignore[attr-defined]
        elif command == ARM:  # armed (flag 128), still GUIDED
            asyncio.get_running_loop().call_soon(veh.heartbeat, 129, 4)

    veh.transport.on_send = act_without_ack
    await net.commands.set_mode(3, "GUIDED")
    await net.commands.arm(3)
    v = net.fleet.get(3)
    assert (v.mode, v.armed) == ("GUIDED", True)
    stats = net.commands.stats
    assert [c.command for c in veh.commands] == [SET_MODE, ARM]  # one copy each, no resend
    assert (stats["shown"], stats["timeouts"], stats["accepted"]) == (2, 0, 0)
    assert clock.now == 0.0  # no timeout ran out


async def test_set_mode_not_reached_and_unknown(rig: RigT) -> None:
    net, _veh, clock = rig
    task = asyncio.create_task(net.commands.set_mode(3, "LOITER", timeout=0.1))
    await clock.waiting(0.1)  # acked; now the wait for a heartbeat that shows LOITER
    clock.advance(0.1)
    with pytest.raises(CommandError) as info:
        await task
    assert info.value.result == "MODE_NOT_REACHED" and "heartbeat shows STABILIZE" in str(
        info.value
    )
    with pytest.raises(CommandError) as info:
        await net.commands.set_mode(3, "WARP")
    assert info.value.result == "UNKNOWN_MODE" and "GUIDED" in str(info.value)


async def test_refusal_names_the_vehicles_reason_sent_just_after_the_ack(rig: RigT) -> None:
    """ArduPilot's "PreArm: ..." may come a little after the refusing COMMAND_ACK: the reason
    waits for it (at most 0.5 s); an older STATUSTEXT (> 0.3 s before) is not the reason."""
    net, veh, _ = rig
    veh.transport.inject(veh.frame(mavlink.MAVLink_statustext_message(2, b"PreArm: stale", 0, 0)))
    await asyncio.sleep(0.35)  # the network's (monotonic) clock: > 0.3 s old at the refusal
    veh.script[ARM] = [mavlink.MAV_RESULT_FAILED]
    task = asyncio.create_task(net.commands.command(3, ARM, 1.0))
    await asyncio.sleep(0.05)  # the ack came and the refusal waits for a reason
    assert not task.done()
    text = b"PreArm: Battery below\nminimum"
    veh.transport.inject(veh.frame(mavlink.MAVLink_statustext_message(2, text, 0, 0)))
    with pytest.raises(CommandError) as info:
        await task
    assert info.value.reason == "PreArm: Battery below minimum"
    assert str(info.value) == (
        "vehicle 3: MAV_CMD_COMPONENT_ARM_DISARM refused: MAV_RESULT_FAILED: "
        '"PreArm: Battery below minimum"'
    )
