"""Replays of the recorded ArduCopter 4.7 SITL sessions (tests/data/ardupilot/) against the mock.

The ground station's frames of a recording (sysid 255) are sent to the mock's ArduPilot
personality in their order, byte for byte; what the mock answers is compared, in order, with
what ArduCopter answered: the message types and the fields that matter. The next request goes
out only once the mock has answered the previous one as often as ArduCopter did (waiting on a
condition, never a fixed delay). Times are vehicle time.
"""

from __future__ import annotations

import asyncio
import math
import struct
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.mission import load_mission
from gcs_alliance.mission.fallback import fallback_routes, vehicle_items
from gcs_alliance.mission.items import ardupilot_item_refusal
from sitl_mock import Swarm, SwarmConfig

from .conftest import Client, connect
from .tlog import Frame, read_tlog

pytestmark = pytest.mark.network

#: The recording's home (HOME_POSITION / mission item 0), the mock's origin for the replays.
HOME = (-35.363261, 149.1652299, 584.09)
SPEEDUP = 20.0

MISSION_ANSWERS = frozenset(
    {"MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT"}
)
MISSION_TEXTS = frozenset({"Flight plan received", "Mission upload timeout"})


def f32(x: float) -> float | str:
    return "nan" if math.isnan(x) else float(struct.unpack("<f", struct.pack("<f", x))[0])


def key(m: Any) -> tuple[Any, ...]:
    """The fields that matter of one vehicle answer."""
    t = m.get_type()
    if t == "MISSION_REQUEST" or t == "MISSION_REQUEST_INT":
        return (t, m.seq, m.mission_type)
    if t == "MISSION_ACK":
        return (t, m.type, m.mission_type)
    if t == "MISSION_COUNT":
        return (t, m.count, m.mission_type)
    if t == "MISSION_ITEM_INT":
        return (
            t, m.seq, m.frame, m.command, m.autocontinue,
            *(f32(p) for p in (m.param1, m.param2, m.param3, m.param4)),
            m.x, m.y, round(m.z, 1), m.mission_type,
        )  # fmt: skip
    if t == "STATUSTEXT":
        return (t, m.severity, m.text)
    return (t,)


def exchanges(
    frames: Sequence[Frame], sent: Callable[[Any], bool], answer: Callable[[Any], bool]
) -> list[tuple[Frame, list[Any]]]:
    """Each ground-station frame ``sent`` picks, with the vehicle answers (``answer``) that
    followed it before the next such frame."""
    out: list[tuple[Frame, list[Any]]] = []
    for f in frames:
        if f.from_gcs and sent(f.msg):
            out.append((f, []))
        elif not f.from_gcs and out and answer(f.msg):
            out[-1][1].append(f.msg)
    return out


class Recorder:
    """Collects the mock's answers that ``answer`` picks, with the sim time they arrived."""

    def __init__(self, client: Client, swarm: Swarm, answer: Callable[[Any], bool]) -> None:
        self.got: list[tuple[float, Any]] = []
        self._answer = answer
        self._swarm = swarm
        self._client = client
        self._seen = 0

    def poll(self) -> None:
        rx = self._client.received
        for m in rx[self._seen :]:
            if self._answer(m):
                self.got.append((self._swarm.sim_time, m))
        self._seen = len(rx)

    async def until_count(self, n: int, timeout: float) -> None:
        async with asyncio.timeout(timeout):
            while True:
                self.poll()
                if len(self.got) >= n:
                    return
                await self._client.wait("", lambda m: True, timeout)


def is_mission_answer(m: Any) -> bool:
    t = m.get_type()
    return t in MISSION_ANSWERS or (t == "STATUSTEXT" and m.text in MISSION_TEXTS)


@pytest.fixture
async def ardupilot() -> Any:
    cfg = SwarmConfig(count=1, speedup=SPEEDUP, autopilot="ardupilot", origin=HOME, base_port=0)
    async with Swarm(cfg) as swarm:
        c = await connect(swarm, 1)
        try:
            yield swarm, c
        finally:
            c.close()


async def replay(
    swarm: Swarm, client: Client, ex: list[tuple[Frame, list[Any]]], timeout: float = 5.0
) -> tuple[list[tuple[float, Any]], list[float]]:
    """Send each exchange's frame once the previous answers are in; the mock's answers (with
    their arrival sim time) and the sim time each frame went out."""
    rec = Recorder(client, swarm, is_mission_answer)
    sent_at: list[float] = []
    want = 0
    for frame, answers in ex:
        sent_at.append(swarm.sim_time)
        client.send_raw(frame.raw)
        want += len(answers)
        try:
            await rec.until_count(want, timeout)
        except TimeoutError:
            break  # the comparison after says what is missing
    await client.flush(swarm)
    rec.poll()
    return rec.got, sent_at


async def test_mission_param4_replay(ardupilot: tuple[Swarm, Client]) -> None:
    """Scenario 1: every mission answer ArduCopter gave, in order, field for field: requests
    with MISSION_REQUEST, INVALID_PARAM4 for the NaN item, the cut and mixed missions, home as
    item 0, normalised downloads, CLEAR_ALL, the upload timeout and the NaN matrix."""
    swarm, client = ardupilot
    frames = read_tlog("mission_param4")
    ex = exchanges(frames, lambda m: m.get_type().startswith("MISSION_"), is_mission_answer)
    got, sent_at = await replay(swarm, client, ex)
    recorded = [key(m) for _, answers in ex for m in answers]
    assert len(recorded) > 150
    assert [key(m) for _, m in got] == recorded
    # the silent client (H): 7 re-requests a second apart, cancelled 8 s after the last item
    k = next(
        i for i, (_, a) in enumerate(ex) if [x.get_type() for x in a].count("MISSION_REQUEST") == 8
    )
    start = sent_at[k]
    cancel = next(
        t
        for t, m in got
        if t >= start and m.get_type() == "MISSION_ACK" and m.type == 15  # OPERATION_CANCELLED
    )
    repeats = [m for t, m in got if start <= t <= cancel and m.get_type() == "MISSION_REQUEST"]
    assert cancel - start >= 8.0 - 0.25  # one slow tick (0.2 s) of margin
    assert [m.seq for m in repeats[-8:]] == [1] * 8


def test_todays_fallback_is_refused_and_the_fixed_one_accepted() -> None:
    """The fallback the ground station sent in the recording (NAV_LOITER_TIME param4 NaN) is
    refused with INVALID_PARAM4 by the rule the mock applies; today's vehicle_items are not."""
    frames = read_tlog("mission_param4")
    items = [f.msg for f in frames if f.from_gcs and f.msg.get_type() == "MISSION_ITEM_INT"]
    nan_loiter = [
        m for m in items if m.command == mavlink.MAV_CMD_NAV_LOITER_TIME and math.isnan(m.param4)
    ]
    assert nan_loiter
    from gcs_alliance.mission.items import Item

    def as_item(m: Any) -> Item:
        return Item(
            m.seq, m.frame, m.command, m.current, m.autocontinue,
            m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z,
        )  # fmt: skip

    assert {ardupilot_item_refusal(as_item(m)) for m in nan_loiter} == {
        mavlink.MAV_MISSION_INVALID_PARAM4
    }
    m = load_mission(Path(__file__).parents[2] / "configs" / "paper_drones2022.yaml")
    routes = fallback_routes(m)
    for s in m.sysids:
        mission = vehicle_items(m, routes[s], home_item=True, geodesy="flat")[0]
        assert all(ardupilot_item_refusal(it) is None for it in mission), s


async def test_fixed_fallback_upload_accepted(ardupilot: tuple[Swarm, Client]) -> None:
    """vehicle_items' fallback mission for configs/paper_drones2022.yaml, uploaded to the mock
    as the ground station uploads it: every item asked for with MISSION_REQUEST, MISSION_ACK 0
    and "Flight plan received"."""
    swarm, client = ardupilot
    m = load_mission(Path(__file__).parents[2] / "configs" / "paper_drones2022.yaml")
    s = m.sysids[0]
    items = vehicle_items(m, fallback_routes(m)[s], home_item=True, geodesy="flat")[0]
    ack = client.expect("MISSION_ACK")
    text = client.expect("STATUSTEXT", lambda t: t.text == "Flight plan received")
    asked: list[int] = []
    req = client.expect("MISSION_REQUEST")
    client.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0))
    async with asyncio.timeout(20):
        while True:
            done, _ = await asyncio.wait({req, ack}, return_when=asyncio.FIRST_COMPLETED)
            if ack in done:
                break
            seq = req.result().seq
            asked.append(seq)
            it = items[seq]
            req = client.expect("MISSION_REQUEST")
            client.send(mavlink.MAVLink_mission_item_int_message(
                1, 1, it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0))  # fmt: skip
        await text
    assert ack.result().type == mavlink.MAV_MISSION_ACCEPTED
    assert asked == list(range(len(items)))
    assert len(swarm.vehicle(1).mission.missions[0]) == len(items)


#: Parameters ArduCopter answered that the mock does not model (it stays silent on them).
NOT_MODELLED = frozenset(
    {
        "FENCE_ALT_MIN", "FENCE_AUTOENABLE", "FENCE_OPTIONS", "FENCE_TOTAL", "AVOID_MARGIN",
        "AVOID_BEHAVE", "AVOID_BACKUP_SPD", "FS_OPTIONS", "MAV_OPTIONS", "MAV1_POSITION",
    }
)  # fmt: skip


def named(name: str) -> Callable[[Any], bool]:
    return lambda m: bool(m.param_id == name)


@pytest.mark.parametrize("scenario", ["fence", "gcs_loss"])
async def test_parameter_replay(ardupilot: tuple[Swarm, Client], scenario: str) -> None:
    """Scenarios 4 and 5: the recorded PARAM_REQUEST_READs and PARAM_SETs (the ones the mock
    models), in order: each PARAM_VALUE has ArduCopter's value."""
    _, client = ardupilot

    def sent(m: Any) -> bool:
        t = m.get_type()
        return t in ("PARAM_REQUEST_READ", "PARAM_SET") and m.param_id not in NOT_MODELLED

    def answer(m: Any) -> bool:
        return m.get_type() == "PARAM_VALUE"

    ex = exchanges(read_tlog(scenario), sent, answer)
    assert len(ex) >= 5
    for frame, answers in ex:
        name = frame.msg.param_id
        want = [a for a in answers if a.param_id == name]
        assert want, name
        got = await client.request_raw(frame.raw, "PARAM_VALUE", named(name))
        assert f32(got.param_value) == f32(want[0].param_value), name


def vehicle_times(frames: Sequence[Frame]) -> list[float]:
    """Each frame's vehicle time (s): the last time_boot_ms the vehicle had sent by then."""
    t = 0.0
    out = []
    for f in frames:
        ms = getattr(f.msg, "time_boot_ms", None)
        if not f.from_gcs and ms is not None:
            t = ms / 1000.0
        out.append(t)
    return out


@pytest.mark.parametrize("scenario", ["guided_flight", "loiter_no_rc"])
async def test_command_and_mode_replay(scenario: str) -> None:
    """Scenarios 2 and 3: the recorded COMMAND_LONGs (but SET_MESSAGE_INTERVAL), SET_MODEs,
    setpoints and RC overrides, each sent at its recorded vehicle time to a mock that passes
    pre-arm at 42 s as ArduCopter did: the same COMMAND_ACK results in order (arming too early
    FAILED, NAV_TAKEOFF disarmed or outside GUIDED FAILED, none for SET_MODE), and after every
    accepted mode change a HEARTBEAT in that mode."""
    frames = read_tlog(scenario)
    times = vehicle_times(frames)

    def sent(m: Any) -> bool:
        t = m.get_type()
        if t in ("SET_MODE", "SET_POSITION_TARGET_LOCAL_NED", "RC_CHANNELS_OVERRIDE"):
            return True
        return t == "COMMAND_LONG" and m.command != 511

    ex = exchanges(frames, sent, lambda m: m.get_type() == "COMMAND_ACK")
    when = {id(f): t for f, t in zip(frames, times, strict=True)}
    cfg = SwarmConfig(
        count=1, speedup=SPEEDUP, autopilot="ardupilot", origin=HOME, base_port=0,
        ready_after_s=42.0,
    )  # fmt: skip
    async with Swarm(cfg) as swarm:
        client = await connect(swarm, 1)
        try:
            got: list[tuple[int, int]] = []
            for frame, answers in ex:
                await swarm.wait_sim_time(when[id(frame)], timeout=30)
                msg = frame.msg
                if msg.get_type() in ("SET_POSITION_TARGET_LOCAL_NED", "RC_CHANNELS_OVERRIDE"):
                    client.send_raw(frame.raw)
                    continue
                client.heartbeat()
                mode = None
                if msg.get_type() == "SET_MODE":
                    mode = msg.custom_mode
                elif msg.command == 176:
                    mode = int(msg.param2)
                acks = [a for a in answers if a.command == getattr(msg, "command", -1)]
                hb = client.expect("HEARTBEAT", lambda m, c=mode: m.custom_mode == c)  # type: ignore[misc]
                if acks:
                    ack = await client.request_raw(
                        frame.raw, "COMMAND_ACK", command_is(msg.command)
                    )
                    got.append((ack.command, ack.result))
                else:
                    client.send_raw(frame.raw)
                if mode is not None and (not acks or acks[0].result == 0):
                    async with asyncio.timeout(5):
                        await hb
            await client.flush(swarm)
            recorded = [(a.command, a.result) for _, answers in ex for a in answers]
            assert got == recorded
            assert not [
                m for m in client.received if m.get_type() == "COMMAND_ACK" and m.command == 11
            ]
        finally:
            client.close()


def command_is(command: int) -> Callable[[Any], bool]:
    return lambda m: bool(m.command == command)
