"""Scenario 6 of the ArduCopter 4.7 recordings (tests/data/ardupilot/params_streams_reboot.tlog)
replayed against the mock's ArduPilot personality: what a vehicle sends unasked, the parameter
list, the message requests and intervals, REQUEST_DATA_STREAM and the reboot.

The ground station's recorded frames are sent byte for byte; what the mock answers is compared
with what ArduCopter answered (message types, the fields that matter, rates). Windows are
counted in vehicle time (``time_boot_ms``, TIMESYNC, the mock's sim clock), never after a
fixed wall delay.
"""

from __future__ import annotations

import asyncio
import math
import struct
from collections import Counter
from collections.abc import Callable, Sequence
from itertools import pairwise
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig

from .conftest import Client, connect
from .tlog import Frame, read_tlog

pytestmark = pytest.mark.network

HOME = (-35.363261, 149.1652299, 584.09)
SPEEDUP = 20.0
#: The recorded vehicle set its EKF origin and HOME_POSITION at ~20 s; the mock does both once
#: it is ready, so it is made ready then.
READY_S = 20.0
SCENARIO = "params_streams_reboot"
#: Telemetry ArduCopter would stream when asked (REQUEST_DATA_STREAM ALL) that the mock models.
TELEMETRY = frozenset(
    {
        "ATTITUDE", "BATTERY_STATUS", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "LOCAL_POSITION_NED",
        "MISSION_CURRENT", "SYSTEM_TIME", "SYS_STATUS", "VFR_HUD",
    }
)  # fmt: skip


def f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


@pytest.fixture(scope="module")
def frames() -> list[Frame]:
    return read_tlog(SCENARIO)


def gcs_frames(frames: Sequence[Frame]) -> list[Frame]:
    return [f for f in frames if f.from_gcs and f.msg.get_type() != "HEARTBEAT"]


def passive(frames: Sequence[Frame]) -> list[Any]:
    """What the vehicle sent before the ground station's first request (HEARTBEATs only)."""
    first = next(i for i, f in enumerate(frames) if f.from_gcs and f.msg.get_type() != "HEARTBEAT")
    return [f.msg for f in frames[:first] if not f.from_gcs]


def recorded_params(frames: Sequence[Frame]) -> dict[str, Any]:
    """The recorded PARAM_REQUEST_LIST answer by name (not the index 65535 announcements)."""
    out: dict[str, Any] = {}
    for f in frames:
        m = f.msg
        if not f.from_gcs and m.get_type() == "PARAM_VALUE" and m.param_index != 65535:
            out.setdefault(m.param_id, m)
    return out


async def heartbeats(swarm: Swarm, client: Client, until_s: float) -> None:
    """The recording's ground station: a HEARTBEAT every vehicle second until ``until_s``."""
    while swarm.sim_time < until_s:
        client.heartbeat()
        await swarm.wait_sim_time(swarm.sim_time + 1.0, timeout=30)


@pytest.fixture
async def vehicle() -> Any:
    cfg = SwarmConfig(
        count=1, speedup=SPEEDUP, autopilot="ardupilot", origin=HOME, base_port=0,
        ready_after_s=READY_S,
    )  # fmt: skip
    async with Swarm(cfg) as swarm:
        c = await connect(swarm, 1, ask_streams=False)
        try:
            yield swarm, c
        finally:
            c.close()


async def test_default_traffic_is_heartbeat_timesync_and_home(
    vehicle: tuple[Swarm, Client], frames: list[Frame]
) -> None:
    """Nothing asked for, 40 s: ArduCopter sent HEARTBEAT (1 Hz), TIMESYNC every 10 s, one
    GPS_GLOBAL_ORIGIN and one HOME_POSITION (EKF origin set), STATUSTEXT and PARAM_VALUE, and no
    telemetry stream at all. The mock sends the same kinds, and nothing else."""
    swarm, client = vehicle
    recorded = passive(frames)
    kinds = Counter(m.get_type() for m in recorded)
    assert not set(kinds) & TELEMETRY
    await heartbeats(swarm, client, 41.0)
    last = await client.seen("TIMESYNC", lambda m: m.ts1 >= 40e9, timeout=30)
    got = client.received[: client.received.index(last) + 1]  # what it sent until then
    mine = Counter(m.get_type() for m in got)
    assert set(mine) <= set(kinds), set(mine) - set(kinds)
    assert {"HEARTBEAT", "TIMESYNC", "HOME_POSITION", "GPS_GLOBAL_ORIGIN"} <= set(mine)
    assert mine["HOME_POSITION"] == kinds["HOME_POSITION"] == 1
    assert mine["GPS_GLOBAL_ORIGIN"] == kinds["GPS_GLOBAL_ORIGIN"] == 1
    # TIMESYNC: tc1 0, ts1 the vehicle clock in ns, 10 s apart (as recorded)
    ts = [m.ts1 / 1e9 for m in got if m.get_type() == "TIMESYNC"]
    rec_ts = [m.ts1 / 1e9 for m in recorded if m.get_type() == "TIMESYNC"]
    assert all(m.tc1 == 0 for m in got if m.get_type() == "TIMESYNC")
    gaps, rec_gaps = (
        [b - a for a, b in pairwise(ts)],
        [b - a for a, b in pairwise(rec_ts)],
    )
    assert len(gaps) >= 3 and all(abs(g - 10.0) < 0.05 for g in gaps + rec_gaps), (gaps, rec_gaps)
    # HEARTBEAT once a vehicle second (ArduCopter: 41 in 40 s): as many as the clock's seconds
    n_hb = mine["HEARTBEAT"]
    assert abs(n_hb - ts[-1]) <= 2, (n_hb, ts[-1])
    home = next(m for m in got if m.get_type() == "HOME_POSITION")
    rec_home = next(m for m in recorded if m.get_type() == "HOME_POSITION")
    assert (home.latitude, home.longitude) == (rec_home.latitude, rec_home.longitude)
    assert abs(home.altitude - rec_home.altitude) <= 10  # mm
    assert abs(home.time_usec / 1e6 - READY_S) <= 0.25  # when the EKF origin was set


async def test_parameter_list_types_and_values(
    vehicle: tuple[Swarm, Client], frames: list[Frame]
) -> None:
    """PARAM_REQUEST_LIST: the banner STATUSTEXTs, then every parameter once (index 0..count-1,
    param_count the same in each); every parameter the mock has is one ArduCopter has, with
    ArduCopter's MAV_PARAM_TYPE, and its default value where the mock does not take it from the
    mission (speeds) or the simulator (speedup, battery). PARAM_REQUEST_READ by name answers with
    that parameter's index."""
    _, client = vehicle
    rec = recorded_params(frames)
    request = next(f for f in frames if f.from_gcs and f.msg.get_type() == "PARAM_REQUEST_LIST")
    frame_text = client.expect("STATUSTEXT", lambda m: m.text == "Frame: QUAD/PLUS")
    first = client.expect("PARAM_VALUE", lambda m: m.param_index == 0)
    client.send_raw(request.raw)
    async with asyncio.timeout(10):
        count = (await first).param_count
        await frame_text
    await client.wait("PARAM_VALUE", lambda m: m.param_index == count - 1, timeout=10)
    got = [m for m in client.received if m.get_type() == "PARAM_VALUE"]
    assert sorted(m.param_index for m in got) == list(range(count))
    assert {m.param_count for m in got} == {count}
    banner = [m.text for m in client.received if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("ArduCopter V4.7") for t in banner), banner
    config_driven = {"WPNAV_SPEED", "PILOT_TKOFF_ALT", "BATT_CAPACITY", "SIM_SPEEDUP"}
    checked = 0
    for m in got:
        if m.param_id.startswith("SIM_") and m.param_id not in rec:
            continue  # the mock's own physics limits
        assert m.param_id in rec, f"{m.param_id}: ArduCopter 4.7 has no such parameter"
        want = rec[m.param_id]
        assert m.param_type == want.param_type, m.param_id
        if m.param_id not in config_driven:
            assert f32(m.param_value) == f32(want.param_value), m.param_id
            checked += 1
    assert checked >= 15
    read = next(f for f in frames if f.from_gcs and f.msg.get_type() == "PARAM_REQUEST_READ")
    name = read.msg.param_id  # MAV1_POSITION: the mock has no stream-rate parameters
    assert name not in {m.param_id for m in got}
    answer = await client.request(
        mavlink.MAVLink_param_request_read_message(1, 1, b"FENCE_RADIUS", -1),
        "PARAM_VALUE",
        lambda m: m.param_id == "FENCE_RADIUS",
    )
    assert answer.param_index == next(m.param_index for m in got if m.param_id == "FENCE_RADIUS")


def answers_to(cmd: Any, m: Any) -> bool:
    """Is ``m`` an answer to the COMMAND_LONG ``cmd`` (not a stream): its COMMAND_ACK, the
    MESSAGE_INTERVAL of a 510, the message a 512 or 520 asked for."""
    t = m.get_type()
    if t == "COMMAND_ACK":
        return bool(m.command == cmd.command)
    if cmd.command == 510:
        return t == "MESSAGE_INTERVAL"
    if cmd.command in (512, 520):
        want = int(cmd.param1) if cmd.command == 512 else 148  # AUTOPILOT_VERSION
        return bool(m.get_msgId() == want)
    return False


def command_exchanges(frames: Sequence[Frame]) -> list[tuple[Frame, list[Any]]]:
    """Each recorded COMMAND_LONG before the reboot part, with its answers (:func:`answers_to`)
    up to the ground station's next frame, in order."""
    out: list[tuple[Frame, list[Any]]] = []
    current: tuple[Frame, list[Any]] | None = None
    for f in frames:
        t = f.msg.get_type()
        if f.from_gcs and t == "PARAM_SET":
            break
        if f.from_gcs and t != "HEARTBEAT":
            current = (f, []) if t == "COMMAND_LONG" else None
            if current is not None:
                out.append(current)
        elif not f.from_gcs and current is not None and answers_to(current[0].msg, f.msg):
            current[1].append(f.msg)
    return out


async def test_requests_and_intervals_as_recorded(
    vehicle: tuple[Swarm, Client], frames: list[Frame]
) -> None:
    """Every recorded REQUEST_MESSAGE (512), capabilities request (520), SET/GET_MESSAGE_INTERVAL
    (511/510): the same COMMAND_ACK result, and the same answers in the same order (512/520:
    the ACK first, then the message; 510: MESSAGE_INTERVAL with the same interval, then the
    ACK; ODOMETRY and an unknown id: FAILED and nothing). A requested interval gives that rate
    in vehicle time; -1 stops the stream; 0 (the link's default) is nothing."""
    swarm, client = vehicle
    ex = command_exchanges(frames)
    assert len(ex) >= 18
    await heartbeats(swarm, client, READY_S + 1.0)  # ready, as ArduCopter was at 40 s
    for frame, answers in ex:
        cmd = frame.msg
        start = len(client.received)
        ack = await client.request_raw(frame.raw, "COMMAND_ACK", command_is(cmd.command), 10)
        got = await answers_since(client, start, cmd, len(answers))
        assert [m.get_type() for m in got] == [m.get_type() for m in answers], (cmd, got)
        assert ack.result == answers[-1 if cmd.command == 510 else 0].result
        if cmd.command == 510:
            assert (got[0].message_id, got[0].interval_us) == (
                answers[0].message_id, answers[0].interval_us,
            )  # fmt: skip
        if cmd.command == 511:
            await check_rate(swarm, client, int(cmd.param1), cmd.param2)


def command_is(command: int) -> Callable[[Any], bool]:
    return lambda m: bool(m.command == command)


async def answers_since(client: Client, start: int, cmd: Any, n: int) -> list[Any]:
    """The answers to ``cmd`` received since ``client.received[start]``, once there are ``n``."""
    async with asyncio.timeout(10):
        while True:
            got = [m for m in client.received[start:] if answers_to(cmd, m)]
            if len(got) >= n:
                return got
            await client.wait("", lambda m: True)


async def check_rate(swarm: Swarm, client: Client, msgid: int, interval_us: float) -> None:
    """After SET_MESSAGE_INTERVAL: the rate asked, counted by time_boot_ms over 2 s of vehicle
    time from 0.2 s on; none at all for -1 and 0 (ArduCopter's default on a link is off)."""
    name = mavlink.mavlink_map[msgid].msgname
    t0 = swarm.sim_time + 0.2
    n = await client.count_in_window(name, t0, t0 + 2.0, timeout=20)
    hz = 1e6 / interval_us if interval_us > 0 else 0.0
    assert abs(n - 2.0 * hz) <= max(1.0, 0.02 * 2.0 * hz), (name, interval_us, n)


async def test_request_data_stream_all(vehicle: tuple[Swarm, Client], frames: list[Frame]) -> None:
    """REQUEST_DATA_STREAM ALL at 4 Hz: every stream the mock models of those ArduCopter then
    sent comes at 4 Hz of vehicle time, and none ArduCopter did not send; no ack; start_stop 0
    stops them all (HEARTBEAT and TIMESYNC go on)."""
    swarm, client = vehicle
    start, stop = (f for f in frames if f.from_gcs and f.msg.get_type() == "REQUEST_DATA_STREAM")
    assert (start.msg.req_stream_id, start.msg.req_message_rate, start.msg.start_stop) == (0, 4, 1)
    rec = Counter(
        f.msg.get_type() for f in frames[frames.index(start) : frames.index(stop)] if not f.from_gcs
    )
    assert set(rec) >= TELEMETRY
    await heartbeats(swarm, client, READY_S + 1.0)
    n0 = len(client.received)
    sent_at = swarm.sim_time
    client.send_raw(start.raw)
    t0 = sent_at + 0.5
    last = await client.wait_stamped((t0 + 5.0) * 1000.0, timeout=20)
    got = client.received[n0:]
    kinds = Counter(m.get_type() for m in got)
    assert set(kinds) <= set(rec), set(kinds) - set(rec)
    assert set(kinds) >= TELEMETRY, TELEMETRY - set(kinds)
    for name in ("ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "SYSTEM_TIME"):
        n = await client.count_in_window(name, t0, t0 + 5.0)
        assert abs(n - 20) <= 1, (name, n)
    span = last.time_boot_ms / 1000.0 - sent_at  # the unstamped ones: over the whole span
    for name in ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT", "VFR_HUD", "BATTERY_STATUS"):
        assert abs(kinds[name] - 4.0 * span) <= 2, (name, kinds[name], span)
    assert "COMMAND_ACK" not in kinds
    client.send_raw(stop.raw)
    t1 = swarm.sim_time + 0.5
    await heartbeats(swarm, client, t1 + 5.0)
    await client.wait("TIMESYNC", lambda m: m.ts1 >= (t1 + 5.0) * 1e9, timeout=30)
    late = [m for m in client.received if getattr(m, "time_boot_ms", -1) >= t1 * 1000]
    assert not late, Counter(m.get_type() for m in late)


async def test_reboot_as_recorded(vehicle: tuple[Swarm, Client], frames: list[Frame]) -> None:
    """PARAM_SET FENCE_RADIUS 123, GLOBAL_POSITION_INT at 2 Hz, then the recorded reboot (246
    p1 1): COMMAND_ACK 0, then a vehicle whose clock restarts at 0, whose first HEARTBEAT is
    BOOT (base_mode 89, system_status 1), which streams nothing but HEARTBEAT and TIMESYNC
    (message intervals not kept) and keeps FENCE_RADIUS 123. Armed, the reboot is refused."""
    swarm, client = vehicle
    sent = gcs_frames(frames)
    k = next(i for i, f in enumerate(sent) if f.msg.get_type() == "PARAM_SET")
    param_set, interval, reboot = sent[k], sent[k + 1], sent[k + 2]
    assert (interval.msg.command, reboot.msg.command, reboot.msg.param1) == (511, 246, 1)
    rec_after = frames[frames.index(reboot) :]
    rec_ack = next(f.msg for f in rec_after if f.msg.get_type() == "COMMAND_ACK")
    rec_hb = next(f.msg for f in rec_after if not f.from_gcs and f.msg.get_type() == "HEARTBEAT")
    echo = await client.request_raw(
        param_set.raw, "PARAM_VALUE", lambda m: m.param_id == "FENCE_RADIUS"
    )
    assert echo.param_value == 123.0
    ack = await client.request_raw(interval.raw, "COMMAND_ACK", lambda m: m.command == 511)
    assert ack.result == 0
    await client.wait("GLOBAL_POSITION_INT", timeout=10)
    before = swarm.sim_time
    assert before > 1.0
    n_rx = len(client.received)
    ack = await client.request_raw(reboot.raw, "COMMAND_ACK", lambda m: m.command == 246)
    rebooted_at = swarm.sim_time
    assert ack.result == rec_ack.result == 0
    hb = await client.wait("HEARTBEAT", timeout=10)
    assert (hb.base_mode, hb.custom_mode, hb.system_status) == (
        rec_hb.base_mode, rec_hb.custom_mode, rec_hb.system_status,
    )  # fmt: skip
    # the vehicle clock: a TIMESYNC request is answered with its time since the reboot
    ts = await client.request(
        mavlink.MAVLink_timesync_message(0, 42), "TIMESYNC", lambda m: m.ts1 == 42
    )
    uptime = ts.tc1 / 1e9
    assert 0.0 <= uptime <= swarm.sim_time - rebooted_at + 0.05 < before
    await heartbeats(swarm, client, rebooted_at + 12.0)
    after = Counter(m.get_type() for m in client.received[n_rx:])
    assert set(after) <= {"COMMAND_ACK", "HEARTBEAT", "TIMESYNC"}, after
    assert after["HEARTBEAT"] >= 10
    read = next(f for f in rec_after if f.from_gcs and f.msg.get_type() == "PARAM_REQUEST_READ")
    radius = await client.request_raw(
        read.raw, "PARAM_VALUE", lambda m: m.param_id == "FENCE_RADIUS"
    )
    assert radius.param_value == 123.0
    # not traced, ArduPilot's source: no reboot while armed (FAILED, with its reason)
    v = swarm.vehicle(1)
    v.armed = True
    try:
        assert await client.command(246, 1, target=1) == mavlink.MAV_RESULT_FAILED
    finally:
        v.armed = False
    assert math.isclose(float(swarm.state.pos[0, 2]), 0.0)


async def test_reboot_closes_the_tcp_link_as_sitl_does(frames: list[Frame]) -> None:
    """On TCP, ArduCopter SITL acks the reboot, closes the connection (EOF) and takes a new one
    on the same port, whose first HEARTBEAT is the boot one (base_mode 89, system_status 1)."""
    reboot = next(
        f
        for f in frames
        if f.from_gcs and f.msg.get_type() == "COMMAND_LONG" and f.msg.command == 246
    )
    cfg = SwarmConfig(
        count=1, speedup=SPEEDUP, autopilot="ardupilot", origin=HOME, base_port=0, tcp=True,
        ready_after_s=READY_S,
    )  # fmt: skip
    hb = bytes(
        mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mavlink.MAVLink(None, 255, 190))
    )
    async with Swarm(cfg) as swarm, asyncio.timeout(30):
        reader, writer = await asyncio.open_connection("127.0.0.1", swarm.tcp_ports[1])
        parser = mavlink.MAVLink(None)
        writer.write(hb + reboot.raw)
        got: list[Any] = []
        while data := await reader.read(65536):  # until EOF: the vehicle hung up
            got += parser.parse_buffer(data) or []
        writer.close()
        acks = [m for m in got if m.get_type() == "COMMAND_ACK"]
        assert [(a.command, a.result) for a in acks] == [(246, 0)]
        reader, writer = await asyncio.open_connection("127.0.0.1", swarm.tcp_ports[1])
        writer.write(hb)
        parser = mavlink.MAVLink(None)
        first = None
        while first is None:
            msgs = parser.parse_buffer(await reader.read(65536)) or []
            first = next((m for m in msgs if m.get_type() == "HEARTBEAT"), None)
        writer.close()
        assert (first.base_mode, first.system_status) == (89, 1)
        assert swarm.vehicle(1).counters["reboots"] == 1
