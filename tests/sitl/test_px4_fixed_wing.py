"""The mock's PX4 fixed-wing personality (issue 15; PX4 v1.15 documentation and PX4 v1.14-v1.16
source, docs/sitl-mock.md "Fixed-wing personalities"): HEARTBEAT type 1 and PX4's modes,
AUTO.TAKEOFF climbs out along the heading and hands over to Hold (a circle), OFFBOARD flies
straight at a position setpoint and back at a reached one (no loiter circle), at FW_AIRSPD_TRIM
whatever a DO_CHANGE_SPEED says (which Hold flies), velocity-only setpoints keep OFFBOARD alive
but are not flown, and the stream's loss leaves OFFBOARD for Hold. Sim time throughout."""

from __future__ import annotations

import math
from collections.abc import AsyncIterator
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.config import VehicleInit
from sitl_mock.personality import Px4Mode

from .conftest import Client, swarm_client, until
from .test_arduplane import WALL, fly, orbit

pytestmark = pytest.mark.network

OFFBOARD_MAIN = 6
POS_ONLY = 0x0DF8
VEL_ONLY = 0x0DC7


@pytest.fixture
async def px4_plane() -> AsyncIterator[tuple[Swarm, Client]]:
    cfg = SwarmConfig(
        vehicles=[VehicleInit(1, kind="fixed_wing")], speedup=math.inf, autopilot="px4",
        fixed_wing="plane", sim_rate_hz=20.0,
    )  # fmt: skip
    async with swarm_client(cfg) as sc:
        yield sc


def setpoint(
    swarm: Swarm, mask: int, x: float = 0, y: float = 0, z: float = 0, vy: float = 0
) -> Any:
    return mavlink.MAVLink_set_position_target_local_ned_message(
        swarm.vehicle(1).time_boot_ms(), 1, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, x, y, z,
        0, vy, 0, 0, 0, 0, 0, 0)  # fmt: skip


async def take_off(swarm: Swarm, c: Client, alt: float = 40.0) -> None:
    c.send(mavlink.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", alt, 9))
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    assert await c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    amsl = swarm.cfg.origin[2] + alt
    assert (
        await c.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, amsl)
        == 0
    )
    assert swarm.vehicle(1).mode == Px4Mode.TAKEOFF


async def stream(swarm: Swarm, c: Client, seconds: float, make: Any) -> None:
    for _ in range(round(seconds * 10)):
        c.send(make())
        await fly(swarm, 0.1)


async def test_heartbeat_takeoff_and_hold(px4_plane: tuple[Swarm, Client]) -> None:
    swarm, c = px4_plane
    hb = await c.wait("HEARTBEAT", timeout=10)
    assert (hb.type, hb.autopilot, hb.custom_mode) == (
        mavlink.MAV_TYPE_FIXED_WING,
        mavlink.MAV_AUTOPILOT_PX4,
        int(Px4Mode.HOLD),
    )
    await take_off(swarm, c)
    t0 = swarm.sim_time
    await until(swarm, lambda: swarm.vehicle(1).mode == Px4Mode.HOLD, WALL)
    assert swarm.sim_time - t0 < 20.0
    assert abs(-float(swarm.state.pos[0, 2]) - 40.0) < 1.0
    assert float(swarm.state.pos[0, 0]) > 50.0  # climbed out along its heading (north)
    _, r = await orbit(swarm, 40.0)
    assert 70.0 <= r <= 100.0, r  # NAV_LOITER_RAD 80
    assert abs(-float(swarm.state.pos[0, 2]) - 40.0) < 1.0


async def test_offboard_flies_positions_not_velocities(px4_plane: tuple[Swarm, Client]) -> None:
    swarm, c = px4_plane
    await take_off(swarm, c)
    await until(swarm, lambda: swarm.vehicle(1).mode == Px4Mode.HOLD, WALL)
    goal = (0.0, 600.0, -60.0)
    await stream(swarm, c, 1.5, lambda: setpoint(swarm, POS_ONLY, *goal))
    fut = c.expect("COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE)
    c.send(setpoint(swarm, POS_ONLY, *goal))
    c.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1,
                                                OFFBOARD_MAIN, 0, 0, 0, 0, 0))  # fmt: skip
    await stream(swarm, c, 60.0, lambda: setpoint(swarm, POS_ONLY, *goal))
    assert fut.done() and fut.result().result == 0
    assert swarm.vehicle(1).mode == Px4Mode.OFFBOARD
    pts = []
    for _ in range(400):
        await stream(swarm, c, 0.1, lambda: setpoint(swarm, POS_ONLY, *goal))
        pts.append(swarm.state.pos[0, :2].copy())
    # PX4 flies straight at the point and back at it once past, never a loiter circle at
    # NAV_LOITER_RAD (80 m): the pursuit keeps within its tightest turns of it (R = 19 m at
    # 15 m/s and 50 degrees)
    dist = np.hypot(*(np.array(pts) - np.array(goal[:2])).T)
    assert dist.max() < 50.0, (dist.min(), dist.max())
    assert abs(float(swarm.state.pos[0, 2]) - goal[2]) < 1.0
    # its airspeed is FW_AIRSPD_TRIM, changed at 1 m/s^2; a DO_CHANGE_SPEED is acked, not flown
    assert float(np.hypot(*swarm.state.vel[0, :2])) == pytest.approx(15.0, abs=0.1)
    c.send(mavlink.MAVLink_param_set_message(1, 1, b"FW_AIRSPD_TRIM", 18.0, 9))
    await stream(swarm, c, 2.0, lambda: setpoint(swarm, POS_ONLY, *goal))
    assert 16.5 <= float(np.hypot(*swarm.state.vel[0, :2])) <= 17.5  # 1 m/s^2: 17 m/s
    await stream(swarm, c, 2.0, lambda: setpoint(swarm, POS_ONLY, *goal))
    assert float(np.hypot(*swarm.state.vel[0, :2])) == pytest.approx(18.0, abs=0.05)
    ack = c.expect("COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_DO_CHANGE_SPEED)
    c.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 0,
                                                12.0, -1, 0, 0, 0, 0))  # fmt: skip
    await stream(swarm, c, 10.0, lambda: setpoint(swarm, POS_ONLY, *goal))
    assert ack.done() and ack.result().result == 0
    assert float(np.hypot(*swarm.state.vel[0, :2])) == pytest.approx(18.0, abs=0.05)
    ignored = swarm.vehicle(1).counters["setpoints_ignored"]
    await stream(swarm, c, 20.0, lambda: setpoint(swarm, VEL_ONLY, vy=-15.0))
    assert swarm.vehicle(1).mode == Px4Mode.OFFBOARD  # the stream keeps OFFBOARD alive
    assert swarm.vehicle(1).counters["setpoints_ignored"] - ignored >= 150
    d = float(np.hypot(*(swarm.state.pos[0, :2] - np.array(goal[:2]))))
    assert d < 150.0, d  # still at the last position, not flying west at 15 m/s
    t_last = swarm.sim_time
    await until(swarm, lambda: swarm.vehicle(1).mode == Px4Mode.HOLD, WALL)
    assert swarm.sim_time - t_last < 2.0  # COM_OF_LOSS_T 0.5 s
    # in Hold (the navigator's), a DO_CHANGE_SPEED is flown
    assert await c.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 12.0, -1) == 0
    await fly(swarm, 10.0)
    assert float(np.hypot(*swarm.state.vel[0, :2])) == pytest.approx(12.0, abs=0.05)
