"""The remaining commands and streams: RTL, home, speed, mission current/start, attitude yaw,
body-frame setpoints, optional streams."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm

from .conftest import Client
from .test_missions import route, upload
from .test_protocol import ACCEPTED, enter_guided, stream_setpoints, take_off

pytestmark = pytest.mark.network


async def test_rtl_returns_home_and_lands(swarm: Swarm, client: Client, autopilot: str) -> None:
    await take_off(swarm, client, autopilot, 10.0)
    await enter_guided(swarm, client, autopilot, 3.0, 0.0)
    await stream_setpoints(swarm, client, 10.0, vx=3.0, vy=0.0)
    assert swarm.true_state().positions[1, 0] > 20
    assert await client.command(20, target=2) == ACCEPTED
    assert swarm.true_state().modes[1] == "RTL"
    await client.wait("HEARTBEAT", lambda m: not m.base_mode & 128, timeout=10)
    st = swarm.true_state()
    np.testing.assert_allclose(st.positions[1], [0.0, 20.0, 0.0], atol=2.5)  # home, on the ground
    # RTL climbs to RTL_ALT (15 m) first: the highest point of the return
    assert not st.armed[1]


async def test_home_speed_and_capabilities(swarm: Swarm, client: Client) -> None:
    av = client.expect("AUTOPILOT_VERSION")
    assert await client.command(520, 1, target=2) == ACCEPTED
    async with asyncio.timeout(5):
        assert (await av).capabilities & 4
    home = client.expect("HOME_POSITION")
    assert await client.command(410, target=2) == ACCEPTED
    async with asyncio.timeout(5):
        assert (await home).y == 20.0
    lat, lon, _ = swarm._ctx.geo.point_to_global(10.0, 30.0, 0.0)
    # the new home: ArduPilot also sends HOME_POSITION once when it becomes ready, which may
    # come in between on a loaded machine, with the old home
    home = client.expect("HOME_POSITION", lambda m: abs(m.x - 10.0) < 5.0)
    alt = swarm.cfg.origin[2]
    assert await client.command(179, 0, 0, 0, 0, lat, lon, alt, target=2) == ACCEPTED
    async with asyncio.timeout(5):
        h = await home
    # COMMAND_LONG carries lat/lon as float32: ~0.4 m resolution at this latitude
    assert (h.x, h.y) == (pytest.approx(10.0, abs=0.5), pytest.approx(30.0, abs=0.5))
    assert await client.command(179, 0, 0, 0, 0, 95.0, lon, alt, target=2) != ACCEPTED
    assert await client.command(178, 1, 7.5, target=2) == ACCEPTED
    assert swarm.state.cruise[1] == 7.5
    assert await client.command(178, 1, math.nan, target=2) != ACCEPTED


async def test_mission_current_and_start(swarm: Swarm, client: Client, autopilot: str) -> None:
    assert await upload(client, route(swarm, [(0, 20), (30, 20), (30, 50), (0, 50)])) == 0
    cur = client.expect("MISSION_CURRENT", lambda m: m.seq == 2)
    assert await client.command(224, 2, target=2) == ACCEPTED
    async with asyncio.timeout(5):
        await cur
    assert await client.command(224, 9, target=2) != ACCEPTED
    await take_off(swarm, client, autopilot, 10.0)
    reached = client.expect("MISSION_ITEM_REACHED", lambda m: m.seq == 3)
    assert await client.command(300, 2, 3, target=2) == ACCEPTED  # start from item 2
    assert swarm.true_state().modes[1] in ("AUTO", "MISSION")
    async with asyncio.timeout(15):
        await reached
    seqs = [m.seq for m in client.received if m.get_type() == "MISSION_ITEM_REACHED"]
    assert seqs == [2, 3]


async def test_attitude_yaw_follows_velocity(swarm: Swarm, client: Client, autopilot: str) -> None:
    await take_off(swarm, client, autopilot, 10.0)
    await enter_guided(swarm, client, autopilot, 0.0, 2.0)
    await stream_setpoints(swarm, client, 6.0, vx=0.0, vy=2.0)
    att_fut, vfr_fut = client.expect("ATTITUDE"), client.expect("VFR_HUD")
    await stream_setpoints(swarm, client, 1.5, vx=0.0, vy=2.0)
    async with asyncio.timeout(10):  # sent by now, but maybe not read yet on a loaded machine
        att, vfr = await att_fut, await vfr_fut
    assert att.yaw == pytest.approx(math.pi / 2, abs=0.02)  # flying east
    assert vfr.heading == 90 and vfr.groundspeed == pytest.approx(2.0, abs=0.05)


async def test_body_frame_velocity(swarm: Swarm, client: Client, autopilot: str) -> None:
    await take_off(swarm, client, autopilot, 10.0)
    await enter_guided(swarm, client, autopilot, 0.0, 2.0)
    await stream_setpoints(swarm, client, 6.0, vx=0.0, vy=2.0)  # heading east
    t_end = swarm.sim_time + 6.0
    while swarm.sim_time < t_end:  # BODY_NED: 2 m/s "forward" while heading east
        client.send(
            mavlink.MAVLink_set_position_target_local_ned_message(
                0, 2, 1, 8, 0x0DC7, 0, 0, 0, 2.0, 0.0, 0, 0, 0, 0, 0, 0
            )
        )
        await swarm.wait_sim_time(swarm.sim_time + 0.1, timeout=5)
    np.testing.assert_allclose(swarm.true_state().velocities[1, :2], [0.0, 2.0], atol=0.05)


async def test_optional_streams(swarm: Swarm, client: Client) -> None:
    asked_at = swarm.sim_time
    for msgid in (2, 31):  # SYSTEM_TIME, ATTITUDE_QUATERNION, off by default
        assert await client.command(511, msgid, 200_000, target=2) == ACCEPTED
    q = await client.seen("ATTITUDE_QUATERNION")
    assert q.q1 == pytest.approx(1.0)
    st = await client.seen("SYSTEM_TIME")
    # stamped with the sim clock: after it was asked for, no later than now
    assert int(asked_at * 1000) <= st.time_boot_ms <= swarm.sim_time * 1000
    ready_us = swarm.cfg.ready_after_s * 1e6  # GPS fix from then on (sim time)
    gps = await client.seen("GPS_RAW_INT", lambda m: m.time_usec >= ready_us, timeout=10)
    assert gps.fix_type == 3 and gps.satellites_visible >= 6


async def test_position_velocity_acceleration_setpoint_tracks_a_moving_target(
    swarm: Swarm, client: Client, autopilot: str
) -> None:
    """Mask 0x0C00: position, velocity and acceleration all used (the formation controller's
    form): the vehicle follows a target moving at 3 m/s north, 10 m east of where it was."""
    await take_off(swarm, client, autopilot, 10.0)
    await enter_guided(swarm, client, autopilot, 0.0, 0.0)
    p0 = swarm.true_state().positions[1].copy()
    t0 = swarm.sim_time
    while swarm.sim_time < t0 + 25.0:
        dt = swarm.sim_time - t0
        n, e = p0[0] + 3.0 * dt, p0[1] + 10.0
        client.send(
            mavlink.MAVLink_set_position_target_local_ned_message(
                0, 2, 1, 1, 0x0C00, n, e, -10.0, 3.0, 0, 0, 0, 0, 0, 0, 0
            )
        )
        await swarm.wait_sim_time(swarm.sim_time + 0.1, timeout=5)
    dt = swarm.sim_time - t0
    st = swarm.true_state()
    np.testing.assert_allclose(st.positions[1, :2], [p0[0] + 3.0 * dt, p0[1] + 10.0], atol=0.6)
    np.testing.assert_allclose(st.velocities[1, :2], [3.0, 0.0], atol=0.05)
