"""The mock on the wire, driven with pymavlink over real loopback UDP (both personalities)."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.personality import PERSONALITIES

from .conftest import Client, connect, until

pytestmark = pytest.mark.network

ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
VEL_ONLY = 0x0DC7
ACC_ONLY = 0x0C3F
VEL_ACC_Z = 0x0C03  # velocity xy + acceleration, z position held


def mode_number(autopilot: str, name: str) -> int:
    return PERSONALITIES[autopilot].mode(name).custom_mode


async def set_mode(c: Client, autopilot: str, name: str) -> int:
    cm = mode_number(autopilot, name)
    if autopilot == "px4":
        return await c.command(176, 1, (cm >> 16) & 0xFF, (cm >> 24) & 0xFF, target=2)
    return await c.command(176, 1, cm, target=2)


def setpoint(
    vx: float = 0.0,
    vy: float = 0.0,
    z: float = -10.0,
    mask: int = VEL_ACC_Z,
    ax: float = 0.0,
    ay: float = 0.0,
    target: int = 2,
) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_position_target_local_ned_message(
        0, target, 1, 1, mask, 0, 0, z, vx, vy, 0, ax, ay, 0, 0, 0
    )


async def take_off(swarm: Swarm, c: Client, autopilot: str, alt: float = 10.0) -> None:
    await swarm.wait_sim_time(1.5, timeout=5)
    if autopilot == "ardupilot":
        assert await set_mode(c, autopilot, "GUIDED") == ACCEPTED
        assert await c.command(400, 1, target=2) == ACCEPTED
        assert await c.command(22, 0, 0, 0, 0, 0, 0, alt, target=2) == ACCEPTED
    else:
        assert await c.command(400, 1, target=2) == ACCEPTED
        amsl = swarm.cfg.origin[2] + alt
        assert (
            await c.command(22, math.nan, 0, 0, math.nan, math.nan, math.nan, amsl, target=2)
            == ACCEPTED
        )
    await c.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == 2, timeout=10)
    assert swarm.true_state().positions[1, 2] == pytest.approx(-alt, abs=0.6)


async def enter_guided(swarm: Swarm, c: Client, autopilot: str, vx: float, vy: float) -> None:
    """Stream a first setpoint, then switch to GUIDED/OFFBOARD."""
    c.send(setpoint(vx, vy))
    if autopilot == "px4":
        assert await set_mode(c, autopilot, "OFFBOARD") == ACCEPTED


async def stream_setpoints(swarm: Swarm, c: Client, seconds: float, **kw: Any) -> None:
    """Send a setpoint every 0.1 s of sim time for ``seconds`` of sim time."""
    t_end = swarm.sim_time + seconds
    while swarm.sim_time < t_end:
        c.send(setpoint(**kw))
        await swarm.wait_sim_time(swarm.sim_time + 0.1, timeout=5)


async def test_heartbeat_and_default_streams(swarm: Swarm, client: Client, autopilot: str) -> None:
    """What a client sees: on PX4 unasked, on ArduPilot once asked (``connect``)."""
    p = PERSONALITIES[autopilot]
    hb = await client.wait("HEARTBEAT")
    assert hb.get_srcSystem() == 2 and hb.get_srcComponent() == 1
    assert hb.autopilot == p.autopilot and hb.type == 2
    assert hb.custom_mode == p.mode(p.default_mode).custom_mode
    assert hb.base_mode & 1 and not hb.base_mode & 128 and hb.system_status == 3
    if autopilot == "ardupilot":
        assert hb.base_mode == 81  # custom | stabilize | manual input, disarmed in STABILIZE
    t0 = swarm.sim_time
    window_s = 5.0
    late = await client.wait_stamped((t0 + window_s) * 1000.0)  # all sent until t0 + 5 is here
    names = {m.get_type() for m in client.received}
    for name in (
        "SYS_STATUS",
        "BATTERY_STATUS",
        "GPS_RAW_INT",
        "GLOBAL_POSITION_INT",
        "LOCAL_POSITION_NED",
        "ATTITUDE",
        "EXTENDED_SYS_STATE",
        "HOME_POSITION",  # 0.2 Hz: at least one in any 5 s
    ):
        assert name in names, name
    lpn = [m for m in client.received if m.get_type() == "LOCAL_POSITION_NED"]
    assert (lpn[-1].x, lpn[-1].y, lpn[-1].z) == (0.0, 20.0, 0.0)  # vehicle 2 starts at (0, 20)
    gpi = [m for m in client.received if m.get_type() == "GLOBAL_POSITION_INT"][-1]
    assert gpi.lat == round(swarm.cfg.origin[0] * 1e7) and gpi.alt == round(
        swarm.cfg.origin[2] * 1000
    )
    ss = [m for m in client.received if m.get_type() == "SYS_STATUS"][-1]
    assert ss.onboard_control_sensors_health & 0x10000020 == 0x10000020  # pre-arm + GPS healthy
    # time_boot_ms is the sim clock (speedup 20): stamped at or before the sim time it arrived
    assert (t0 + window_s) * 1000 <= late.time_boot_ms <= swarm.sim_time * 1000 + 1
    # default 4 Hz of sim time: 20 stamps in a 5 s window, give or take one at an edge
    n = await client.count_in_window("LOCAL_POSITION_NED", t0, t0 + window_s)
    assert abs(n - 4.0 * window_s) <= 1


async def test_message_interval_and_data_stream(
    swarm: Swarm, client: Client, autopilot: str
) -> None:
    assert await client.command(511, 32, 20_000, target=2) == ACCEPTED  # LPN at 50 Hz
    assert await client.command(511, 30, -1, target=2) == ACCEPTED  # ATTITUDE off
    mi = client.expect("MESSAGE_INTERVAL")
    assert await client.command(510, 32, target=2) == ACCEPTED
    assert (await asyncio.wait_for(mi, 5)).interval_us == 20_000
    assert await client.command(511, 9999, 1000, target=2) != ACCEPTED  # cannot stream that

    # Count by the messages' own time_boot_ms (sim time) in a window that starts after the
    # change took effect, once a message stamped past its end has arrived: the count is then a
    # property of the stream, not of when the loop got round to reading it. A strictly periodic
    # stream has rate * window stamps in a half-open window, give or take one at an edge.
    window_s = 2.0
    t0 = swarm.sim_time + 0.5
    n = await client.count_in_window("LOCAL_POSITION_NED", t0, t0 + window_s)
    assert abs(n - 50.0 * window_s) <= 1
    assert await client.count_in_window("ATTITUDE", t0, t0 + window_s) == 0
    if autopilot == "ardupilot":  # REQUEST_DATA_STREAM: EXTRA1 (ATTITUDE) at 10 Hz
        client.send(mavlink.MAVLink_request_data_stream_message(2, 1, 10, 10, 1))
        first = await client.wait("ATTITUDE", timeout=10)  # it was off: this one is the new stream
        t0 = first.time_boot_ms / 1000.0 + 0.5
        n = await client.count_in_window("ATTITUDE", t0, t0 + window_s)
        assert abs(n - 10.0 * window_s) <= 1


async def test_request_message(swarm: Swarm, client: Client, autopilot: str) -> None:
    av = client.expect("AUTOPILOT_VERSION")
    assert await client.command(512, 148, target=2) == ACCEPTED
    caps = (await asyncio.wait_for(av, 5)).capabilities
    assert caps & 4 and caps & 8192  # MISSION_INT, MAVLINK2
    c_cast = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST  # INT32 parameters' encoding
    bytewise = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert (caps & c_cast, caps & bytewise) == (
        (c_cast, 0) if autopilot == "ardupilot" else (0, bytewise)
    )
    assert not caps & mavlink.MAV_PROTOCOL_CAPABILITY_COMPASS_CALIBRATION
    home = client.expect("HOME_POSITION")
    assert await client.command(512, 242, target=2) == ACCEPTED
    h = await asyncio.wait_for(home, 5)
    assert (h.x, h.y, h.z) == (0.0, 20.0, 0.0)
    assert await client.command(512, 12345, target=2) == PERSONALITIES[autopilot].refusal


async def test_params(swarm: Swarm, client: Client, autopilot: str) -> None:
    first = client.expect("PARAM_VALUE", lambda m: m.param_index == 0)
    client.send(mavlink.MAVLink_param_request_list_message(2, 1))
    count = (await asyncio.wait_for(first, 5)).param_count
    await client.wait("PARAM_VALUE", lambda m: m.param_index == count - 1)
    names = {m.param_id for m in client.received if m.get_type() == "PARAM_VALUE"}
    assert len(names) == count >= 10
    name = "WPNAV_SPEED" if autopilot == "ardupilot" else "MPC_XY_CRUISE"
    value = 800.0 if autopilot == "ardupilot" else 8.0
    echo = await client.request(
        mavlink.MAVLink_param_set_message(2, 1, name.encode(), value, 9),
        "PARAM_VALUE",
        lambda m: m.param_id == name,
    )
    assert echo.param_value == pytest.approx(value) and echo.param_count == count
    read = await client.request(
        mavlink.MAVLink_param_request_read_message(2, 1, name.encode(), -1),
        "PARAM_VALUE",
        lambda m: m.param_id == name,
    )
    assert read.param_value == pytest.approx(value)
    assert swarm.state.cruise[1] == pytest.approx(8.0)
    sysid_name = "MAV_SYSID" if autopilot == "ardupilot" else "MAV_SYS_ID"
    ro = await client.request(
        mavlink.MAVLink_param_request_read_message(2, 1, sysid_name.encode(), -1),
        "PARAM_VALUE",
        lambda m: m.param_id == sysid_name,
    )
    assert ro.param_type == (4 if autopilot == "ardupilot" else 6)  # INT16 as ArduCopter / INT32


async def test_refusals_before_ready(autopilot: str) -> None:
    """No position yet (GPS fix and pre-arm after ready_after_s): arming and the modes that
    need a position are refused. The vehicle is never ready in this test (ready_after_s far
    beyond it), so the refusal does not race the sim clock."""
    refusal = PERSONALITIES[autopilot].refusal
    cfg = SwarmConfig(count=3, speedup=20.0, autopilot=autopilot, ready_after_s=1e6)  # type: ignore[arg-type]
    async with Swarm(cfg) as swarm:
        c = await connect(swarm, 2)
        try:
            assert await c.command(400, 1, target=2) == refusal
            assert (
                await set_mode(c, autopilot, "LOITER" if autopilot == "ardupilot" else "POSCTL")
                == refusal
            )
            if autopilot == "ardupilot":  # as ArduCopter 4.7 SITL said (sev 2, "Arm:")
                text = await c.seen("STATUSTEXT", lambda m: m.text.startswith("Arm: EKF"))
                assert text.text == "Arm: EKF attitude is bad" and text.severity == 2
            else:
                text = await c.seen("STATUSTEXT", lambda m: m.text.startswith("PreArm"))
                assert text.text == "PreArm: Need Position Estimate"
            assert not swarm.true_state().armed[1]
            gps = await c.wait("GPS_RAW_INT", timeout=10)
            assert gps.fix_type == 1  # no fix
        finally:
            c.close()


async def test_refusals(swarm: Swarm, client: Client, autopilot: str) -> None:
    refusal = PERSONALITIES[autopilot].refusal
    await swarm.wait_sim_time(1.5, timeout=5)
    assert await client.command(22, 0, 0, 0, 0, 0, 0, 10, target=2) == refusal  # disarmed
    assert await client.command(31999, target=2) == UNSUPPORTED
    assert (
        await set_mode(client, autopilot, "AUTO" if autopilot == "ardupilot" else "MISSION")
        == refusal
    )
    if autopilot == "px4":  # OFFBOARD without a setpoint stream
        assert await set_mode(client, autopilot, "OFFBOARD") == TEMP_REJECTED
    # a command for vehicle 3 sent to vehicle 2's port: ignored and counted
    before = swarm.counters(2).get("rx_wrong_target", 0)
    client.send(mavlink.MAVLink_command_long_message(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    await until(swarm, lambda: swarm.counters(2)["rx_wrong_target"] == before + 1)
    assert not swarm.true_state().armed[1]
    # setpoints outside GUIDED/OFFBOARD: ignored and counted
    client.send(setpoint(1.0, 0.0))
    await until(swarm, lambda: swarm.counters(2)["setpoints_ignored_mode"] == 1)
    assert await client.command(400, 1, target=2) == ACCEPTED
    hb = await client.wait("HEARTBEAT", lambda m: m.base_mode & 128)
    # armed on the ground: ArduCopter stays STANDBY until it flies (docs/mavlink.md)
    assert hb.system_status == (3 if autopilot == "ardupilot" else 4)


async def test_velocity_setpoints_and_timeout(swarm: Swarm, client: Client, autopilot: str) -> None:
    await take_off(swarm, client, autopilot, 10.0)
    await enter_guided(swarm, client, autopilot, 2.0, 1.0)
    echo_fut = client.expect("POSITION_TARGET_LOCAL_NED")
    await stream_setpoints(swarm, client, 8.0, vx=2.0, vy=1.0)
    st = swarm.true_state()
    np.testing.assert_allclose(st.velocities[1, :2], [2.0, 1.0], atol=0.05)
    assert st.positions[1, 2] == pytest.approx(-10.0, abs=0.3)  # z position held
    echo = await asyncio.wait_for(echo_fut, 5)
    assert echo.type_mask == VEL_ACC_Z and echo.vx == 2.0
    # NaN and absurd setpoints are refused and counted, never applied
    rejected = swarm.counters(2).get("setpoints_rejected", 0)
    accepted = swarm.counters(2)["setpoints_accepted"]
    client.send(setpoint(math.nan, 1.0))
    client.send(setpoint(1e6, 1.0))
    await until(swarm, lambda: swarm.counters(2)["setpoints_rejected"] == rejected + 2)
    assert swarm.counters(2)["setpoints_accepted"] == accepted
    # stop streaming: after the timeout the vehicle brakes and holds
    timeout_s = PERSONALITIES[autopilot].setpoint_timeout_s
    await stream_setpoints(swarm, client, 0.2, vx=2.0, vy=1.0)
    t_last = swarm.sim_time  # the last setpoint went out 0.1 s before
    await swarm.wait_sim_time(t_last + timeout_s * 0.5, timeout=5)
    assert swarm.counters(2).get("setpoint_timeouts", 0) == 0
    await swarm.wait_sim_time(t_last + timeout_s + 4.0, timeout=30)
    assert swarm.counters(2)["setpoint_timeouts"] == 1
    st = swarm.true_state()
    assert np.linalg.norm(st.velocities[1, :2]) < 0.3
    assert st.modes[1] == ("GUIDED" if autopilot == "ardupilot" else "HOLD")


async def test_acceleration_setpoint(swarm: Swarm, client: Client, autopilot: str) -> None:
    await take_off(swarm, client, autopilot, 10.0)
    await enter_guided(swarm, client, autopilot, 0.0, 0.0)
    await stream_setpoints(swarm, client, 1.0, vx=0.0, vy=0.0)
    v0 = swarm.true_state().velocities[1, :2].copy()
    await stream_setpoints(swarm, client, 3.0, mask=ACC_ONLY, ay=1.0)
    dv = swarm.true_state().velocities[1, :2] - v0
    assert dv[1] == pytest.approx(3.0, abs=0.25) and abs(dv[0]) < 0.1


async def test_global_setpoint_and_land(swarm: Swarm, client: Client, autopilot: str) -> None:
    await take_off(swarm, client, autopilot, 10.0)
    client.send(setpoint(0.0, 0.0))
    if autopilot == "px4":
        assert await set_mode(client, autopilot, "OFFBOARD") == ACCEPTED
    lat, lon, _ = swarm._ctx.geo.point_to_global(30.0, 20.0, 0.0)
    t_end = swarm.sim_time + 20
    while swarm.sim_time < t_end:
        client.send(
            mavlink.MAVLink_set_position_target_global_int_message(
                0, 2, 1, 6, 0x0DF8, round(lat * 1e7), round(lon * 1e7), 15.0, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )
        await swarm.wait_sim_time(swarm.sim_time + 0.1, timeout=5)
    np.testing.assert_allclose(swarm.true_state().positions[1], [30.0, 20.0, -15.0], atol=0.5)
    assert await client.command(21, target=2) == ACCEPTED
    await client.wait("HEARTBEAT", lambda m: not m.base_mode & 128, timeout=10)
    st = swarm.true_state()
    assert st.positions[1, 2] == 0.0 and not st.armed[1]


async def test_timesync(swarm: Swarm, client: Client) -> None:
    sent_at = swarm.sim_time
    reply = await client.request(
        mavlink.MAVLink_timesync_message(0, 123456789), "TIMESYNC", lambda m: m.ts1 == 123456789
    )
    # the vehicle's clock (sim ns) when it answered: after we asked, before we read the answer
    assert int(sent_at * 1e9) <= reply.tc1 <= swarm.sim_time * 1e9


async def test_link_faults(swarm: Swarm, client: Client) -> None:
    swarm.faults(2).set(loss=0.5)
    await swarm.wait_sim_time(swarm.sim_time + 10, timeout=30)
    c = swarm.counters(2)
    sent = c["tx_frames"] + c["dropped_by_fault"]
    assert 0.35 < c["dropped_by_fault"] / sent < 0.65
    t = swarm.sim_time
    dropped = swarm.counters(2)["dropped_by_fault"]
    swarm.faults(2).set(loss=0.0, link_down_at=t + 1, link_up_at=t + 3)
    await client.wait_stamped((t + 3) * 1000.0)  # the link is back up ...
    step_ms = 1000.0 / swarm.cfg.sim_rate_hz
    stamps = [m.time_boot_ms for m in client.received if hasattr(m, "time_boot_ms")]
    # ... and nothing stamped while it was down arrived (a step of slack at each edge)
    assert not [ms for ms in stamps if (t + 1) * 1000 + step_ms <= ms < (t + 3) * 1000 - step_ms]
    assert swarm.counters(2)["dropped_by_fault"] > dropped
    swarm.faults(2).set(die_at=swarm.sim_time + 0.5)
    await swarm.wait_sim_time(swarm.sim_time + 1.0, timeout=5)
    assert not swarm.true_state().alive[1]
    t_dead = swarm.sim_time
    with pytest.raises(TimeoutError):
        await client.command(512, 148, target=2, timeout=0.5)
    # nothing sent after it died: no answer, no message stamped later
    assert not [m for m in client.received if m.get_type() == "AUTOPILOT_VERSION"]
    assert all(
        m.time_boot_ms <= t_dead * 1000 for m in client.received if hasattr(m, "time_boot_ms")
    )


async def test_battery_drain(swarm: Swarm, client: Client) -> None:
    swarm.faults(2).set(battery_drain_per_s=0.1)
    await swarm.wait_sim_time(swarm.sim_time + 5, timeout=30)
    assert swarm.true_state().battery[1] <= 0.51  # 10 % a sim second
    b = await client.wait("BATTERY_STATUS", lambda m: m.battery_remaining <= 51, timeout=10)
    assert b.battery_remaining >= 0
