"""The mock's ArduPlane held to ArduPlane 4.7 SITL (issue 15, acceptance; the recorded facts
are docs/sitl-mock.md, "Fixed-wing personalities"): a velocity setpoint is not flown, a guided
target is, the guided heading, speed and altitude commands are acked and flown. Every duration
is sim time; waits are on conditions under wall timeouts sized for a loaded machine."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Callable
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock import Swarm, SwarmConfig
from sitl_mock.config import VehicleInit

from .conftest import Client, connect, swarm_client, until
from .test_missions import item, upload

pytestmark = pytest.mark.network

HOME = (-35.363261, 149.1652299, 584.09)
WALL = 60.0  # wall seconds for a sim-time condition on a busy machine
GUIDED, LOITER, RTL, TAKEOFF, MANUAL, AUTO = 15, 12, 11, 13, 0, 10
FAILED, DENIED, ACCEPTED = 4, 2, 0


def plane_config(**kw: Any) -> SwarmConfig:
    base: dict[str, Any] = dict(
        vehicles=[VehicleInit(1, kind="fixed_wing")], speedup=math.inf, origin=HOME,
        fixed_wing="plane", autopilot="ardupilot", sim_rate_hz=20.0,
    )  # fmt: skip
    base.update(kw)
    return SwarmConfig(**base)


@pytest.fixture
async def plane() -> AsyncIterator[tuple[Swarm, Client]]:
    async with swarm_client(plane_config()) as sc:
        yield sc


def state(swarm: Swarm) -> tuple[np.ndarray, np.ndarray]:
    s = swarm.state
    return s.pos[0].copy(), s.vel[0].copy()


def course_deg(swarm: Swarm) -> float:
    v = swarm.state.vel[0]
    return math.degrees(math.atan2(v[1], v[0])) % 360.0


def airspeed(swarm: Swarm) -> float:
    v = swarm.state.vel[0]
    return float(math.hypot(v[0], v[1]))


async def set_mode(c: Client, mode: int) -> int:
    return await c.command(mavlink.MAV_CMD_DO_SET_MODE, 1, mode)


async def airborne_guided(swarm: Swarm, c: Client) -> None:
    """TAKEOFF mode + arm, climb to TKOFF_ALT (50 m), then GUIDED."""
    assert await set_mode(c, TAKEOFF) == ACCEPTED
    assert await c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    await until(swarm, lambda: -swarm.state.pos[0, 2] >= 49.0, WALL)
    assert await set_mode(c, GUIDED) == ACCEPTED


async def fly(swarm: Swarm, seconds: float) -> None:
    await swarm.wait_sim_time(swarm.sim_time + seconds)


def fit_circle(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle through (k, 2) points: centre and radius."""
    a = np.column_stack([2 * points, np.ones(len(points))])
    b = (points**2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    centre = sol[:2]
    return centre, float(math.sqrt(sol[2] + centre @ centre))


async def orbit(swarm: Swarm, seconds: float, samples: int = 60) -> tuple[np.ndarray, float]:
    pts = []
    for _ in range(samples):
        await fly(swarm, seconds / samples)
        pts.append(swarm.state.pos[0, :2].copy())
    return fit_circle(np.array(pts))


async def test_heartbeat_modes_and_boot(plane: tuple[Swarm, Client]) -> None:
    _, c = plane
    hb = await c.wait("HEARTBEAT", timeout=10)
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.base_mode, hb.system_status) == (
        mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, MANUAL, 81, 3,
    )  # fmt: skip
    fut = c.expect("HEARTBEAT", lambda m: m.custom_mode == GUIDED)
    assert await set_mode(c, GUIDED) == ACCEPTED
    async with asyncio.timeout(10):
        hb = await fut
    assert (hb.base_mode, hb.system_status) == (89, 3)


async def test_nav_takeoff_refused_takeoff_mode_flies(plane: tuple[Swarm, Client]) -> None:
    swarm, c = plane
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    takeoff = mavlink.MAV_CMD_NAV_TAKEOFF
    assert await c.command(takeoff, 0, 0, 0, 0, 0, 0, 50) == FAILED  # disarmed MANUAL
    assert await set_mode(c, GUIDED) == ACCEPTED
    assert await c.command(takeoff, 0, 0, 0, 0, 0, 0, 50) == FAILED  # disarmed GUIDED
    assert await c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert await c.command(takeoff, 0, 0, 0, 0, 0, 0, 50) == FAILED  # armed GUIDED
    await fly(swarm, 10.0)
    pos, vel = state(swarm)
    assert abs(pos[2]) < 0.1 and np.hypot(*vel[:2]) == 0.0  # sits still, throttle 0
    t0 = swarm.sim_time
    assert await set_mode(c, TAKEOFF) == ACCEPTED
    t = await until(swarm, lambda: -swarm.state.pos[0, 2] >= 49.0, WALL)
    assert 6.0 <= t - t0 <= 14.0  # recorded: 8-9 s to TKOFF_ALT - 1 m
    assert swarm.vehicle(1).mode.name == "TAKEOFF"
    hb = await c.seen("HEARTBEAT", lambda m: m.custom_mode == TAKEOFF and m.system_status == 4, 30)
    assert (hb.type, hb.base_mode) == (mavlink.MAV_TYPE_FIXED_WING, 217)
    await fly(swarm, 60.0)  # it stays in TAKEOFF and circles ~TKOFF_DIST ahead
    centre, r = await orbit(swarm, 40.0)
    assert swarm.vehicle(1).mode.name == "TAKEOFF"
    assert 150.0 <= centre[0] <= 250.0 and abs(centre[1]) < 60.0, centre
    assert 70.0 <= r <= 100.0, r  # WP_LOITER_RAD 80
    assert abs(-swarm.state.pos[0, 2] - 50.0) < 2.0


async def test_velocity_setpoint_is_not_flown(plane: tuple[Swarm, Client]) -> None:
    swarm, c = plane
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    await airborne_guided(swarm, c)
    await fly(swarm, 20.0)
    before, _ = await orbit(swarm, 20.0, 40)
    mask = 0x0DC7  # velocity only
    acks = len([m for m in c.received if m.get_type() == "COMMAND_ACK"])
    for _ in range(200):  # 10 Hz for 20 s of sim time: vy = 15 m/s east
        t_ms = swarm.vehicle(1).time_boot_ms()
        c.send(mavlink.MAVLink_set_position_target_local_ned_message(
            t_ms, 1, 1, 1, mask, 0, 0, 0, 0, 15, 0, 0, 0, 0, 0, 0))  # fmt: skip
        await fly(swarm, 0.1)
    after, r = await orbit(swarm, 30.0, 60)
    assert np.hypot(*(after - before)) < 30.0  # still circling the same point
    assert 70.0 <= r <= 100.0
    assert len([m for m in c.received if m.get_type() == "COMMAND_ACK"]) == acks  # no answer
    assert swarm.vehicle(1).counters["setpoints_ignored"] >= 150


async def test_global_setpoint_uses_only_altitude(plane: tuple[Swarm, Client]) -> None:
    swarm, c = plane
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    await airborne_guided(swarm, c)
    before, _ = await orbit(swarm, 30.0, 40)
    lat = int((HOME[0] + 800 / 111_320) * 1e7)  # 800 m north
    c.send(mavlink.MAVLink_set_position_target_global_int_message(
        0, 1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0x0DF8, lat, int(HOME[1] * 1e7), 70,
        0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    t0 = swarm.sim_time
    t = await until(swarm, lambda: -swarm.state.pos[0, 2] >= 69.5, WALL)
    assert t - t0 < 30.0  # recorded: 50 -> 70 m in ~12 s
    after, _ = await orbit(swarm, 30.0, 40)
    assert np.hypot(*(after - before)) < 30.0  # lat/lon ignored: same orbit centre


async def test_guided_goto_is_flown_then_circled(plane: tuple[Swarm, Client]) -> None:
    swarm, c = plane
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    await airborne_guided(swarm, c)
    lat = int((HOME[0] + 800 / 111_320) * 1e7)
    item = mavlink.MAVLink_mission_item_int_message(
        1, 1, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 2, 1,
        0, 0, 0, 0, lat, int(HOME[1] * 1e7), 60, 0)  # fmt: skip
    ack = await c.request(item, "MISSION_ACK", timeout=10)
    assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_ACCEPTED, 0)
    await fly(swarm, 60.0)
    centre, r = await orbit(swarm, 40.0)
    target = swarm.vehicle(1).ctx.geo.to_ned(lat * 1e-7, HOME[1], HOME[2])
    assert np.hypot(centre[0] - target[0], centre[1] - target[1]) < 25.0, centre
    assert 70.0 <= r <= 100.0, r
    assert abs(-swarm.state.pos[0, 2] - 60.0) < 1.5


async def test_reposition_flies_and_circles_at_its_radius(plane: tuple[Swarm, Client]) -> None:
    swarm, c = plane
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    assert await set_mode(c, TAKEOFF) == ACCEPTED
    assert await c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    await until(swarm, lambda: -swarm.state.pos[0, 2] >= 49.0, WALL)
    lon = int((HOME[1] + 800 / (111_320 * math.cos(math.radians(HOME[0])))) * 1e7)
    msg = mavlink.MAVLink_command_int_message(
        1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0,
        -1, 1, 120, 0, int(HOME[0] * 1e7), lon, 80)  # fmt: skip
    ack = await c.request(msg, "COMMAND_ACK", timeout=10)
    assert ack.result == ACCEPTED and swarm.vehicle(1).mode.name == "GUIDED"
    await fly(swarm, 80.0)
    centre, r = await orbit(swarm, 40.0)
    assert abs(centre[1] - 800.0) < 30.0 and abs(centre[0]) < 30.0, centre
    assert 110.0 <= r <= 135.0, r


async def test_heading_speed_altitude_commands(plane: tuple[Swarm, Client]) -> None:
    swarm, c = plane
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    await airborne_guided(swarm, c)
    await fly(swarm, 10.0)
    heading, speed, alt = (mavlink.MAV_CMD_GUIDED_CHANGE_HEADING,
                           mavlink.MAV_CMD_GUIDED_CHANGE_SPEED,
                           mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE)  # fmt: skip
    assert await c.command(heading, 0, 400, 5) == DENIED
    assert await c.command(heading, 5, 90, 5) == DENIED
    t0 = swarm.sim_time
    assert await c.command(heading, 0, 270, 5) == ACCEPTED
    t = await until(swarm, lambda: abs((course_deg(swarm) - 270 + 180) % 360 - 180) < 2.0, WALL)
    assert t - t0 < 30.0  # recorded: ~9 deg/s, 187 deg in ~21 s
    await fly(swarm, 40.0)  # no guided timeout: still on 270 deg 40 s later
    assert abs((course_deg(swarm) - 270 + 180) % 360 - 180) < 1.0
    assert await c.command(speed, 1, 28, 1) == DENIED  # ground speed
    t0 = swarm.sim_time
    assert await c.command(speed, 0, 28, 1) == ACCEPTED
    t = await until(swarm, lambda: airspeed(swarm) >= 27.9, WALL)
    assert 6.0 <= t - t0 <= 14.0  # recorded: 22 -> 28 m/s in ~9 s
    await fly(swarm, 10.0)
    assert abs(airspeed(swarm) - 28.0) < 0.2
    assert await c.command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 16, -1) == ACCEPTED
    await fly(swarm, 20.0)
    assert abs(airspeed(swarm) - 28.0) < 0.2  # the guided speed slew wins
    z0 = -float(swarm.state.pos[0, 2])
    msg = mavlink.MAVLink_command_int_message(
        1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, alt, 0, 0, 0, 0, 2, 0, 0, 0, 0
    )
    assert (await c.request(msg, "COMMAND_ACK", timeout=10)).result == DENIED  # z = 0
    assert await c.command(alt, 0, 0, 2, 0, 0, 0, z0 + 40) == ACCEPTED
    await fly(swarm, 60.0)
    climbed = -float(swarm.state.pos[0, 2]) - z0
    assert 2.5 <= climbed <= 5.5, climbed  # recorded: 5.9 m in 90 s
    assert abs((course_deg(swarm) - 270 + 180) % 360 - 180) < 1.0
    assert await set_mode(c, LOITER) == ACCEPTED
    assert await c.command(heading, 0, 90, 5) == FAILED  # outside GUIDED
    assert await c.command(speed, 0, 25, 1) == FAILED


async def test_loiter_and_rtl_hold_altitude_and_circle(plane: tuple[Swarm, Client]) -> None:
    swarm, c = plane
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    await airborne_guided(swarm, c)
    c.send(mavlink.MAVLink_set_mode_message(1, 1, LOITER))
    await until(swarm, lambda: swarm.vehicle(1).mode.name == "LOITER", WALL)
    z0 = float(swarm.state.pos[0, 2])
    _, r = await orbit(swarm, 40.0)
    assert abs(float(swarm.state.pos[0, 2]) - z0) < 1.0 and 70.0 <= r <= 100.0
    assert await set_mode(c, RTL) == ACCEPTED
    await fly(swarm, 60.0)
    centre, r = await orbit(swarm, 40.0)
    assert np.hypot(*centre) < 30.0 and 70.0 <= r <= 100.0, (centre, r)
    assert abs(-float(swarm.state.pos[0, 2]) - 100.0) < 1.0  # RTL_ALTITUDE
    assert swarm.vehicle(1).mode.name == "RTL"


def _named(name: str) -> Callable[[Any], bool]:
    return lambda m: bool(m.param_id == name)


async def test_recorded_parameter_names_and_defaults(plane: tuple[Swarm, Client]) -> None:
    swarm, c = plane
    want = {
        "TKOFF_ALT": 50.0, "TKOFF_DIST": 200.0, "WP_LOITER_RAD": 80.0, "WP_RADIUS": 50.0,
        "RTL_RADIUS": 0.0, "AIRSPEED_MIN": 10.0, "AIRSPEED_MAX": 30.0, "AIRSPEED_CRUISE": 22.0,
        "ROLL_LIMIT_DEG": 65.0, "TECS_CLMB_MAX": 5.0, "TECS_SINK_MAX": 5.0, "FS_GCS_ENABL": 0.0,
    }  # fmt: skip
    for name, value in want.items():
        req = mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1)
        got = await c.request(req, "PARAM_VALUE", _named(name), 10)
        assert got.param_value == value, name
    for absent in ("GUID_TIMEOUT", "ARSPD_FBW_MIN", "TRIM_ARSPD_CM", "ALT_HOLD_RTL"):
        c.send(mavlink.MAVLink_param_request_read_message(1, 1, absent.encode(), -1))
    await c.flush(swarm)
    assert swarm.vehicle(1).counters["params_unknown"] == 4


async def test_gcs_failsafe_returns_the_plane(plane: tuple[Swarm, Client]) -> None:
    """ArduPlane has no guided timeout: only FS_GCS_ENABL brings a plane back when the
    ground station goes quiet (FS_LONG_TIMEOUT 5 s, then RTL)."""
    swarm, c = plane
    c.send(mavlink.MAVLink_param_set_message(1, 1, b"FS_GCS_ENABL", 1, 2))
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    await airborne_guided(swarm, c)  # quiet since connecting: the failsafe fired already
    assert swarm.vehicle(1).params.values["gcs_failsafe"] == 1
    c.heartbeat()  # contact again: the failsafe clears, the mode stays
    await until(swarm, lambda: swarm.vehicle(1).failsafe == "", WALL)
    assert await set_mode(c, GUIDED) == ACCEPTED
    c.heartbeat()
    await until(swarm, lambda: swarm.sim_time - swarm.vehicle(1).gcs_last_contact < 1.0, WALL)
    t0 = swarm.vehicle(1).gcs_last_contact
    t = await until(swarm, lambda: swarm.vehicle(1).mode.name == "RTL", WALL)
    assert 5.0 <= t - t0 <= 7.0


async def test_mixed_fleet_speaks_both_personalities() -> None:
    """Three ArduPlane vehicles and two ArduCopter ones in one swarm: each its own HEARTBEAT
    type and mode numbers; the copter takes off in GUIDED by command, the plane refuses."""
    kinds = ["fixed_wing"] * 3 + ["multirotor"] * 2
    cfg = plane_config(vehicles=[VehicleInit(k + 1, (0.0, 30.0 * k, 0.0), kind)  # type: ignore[arg-type]
                                 for k, kind in enumerate(kinds)])  # fmt: skip
    async with Swarm(cfg) as swarm:
        clients = {}
        try:
            for key in (3, 4):
                async with asyncio.timeout(10):
                    clients[key] = await connect(swarm, key)
            hb3 = await clients[3].wait("HEARTBEAT", timeout=10)
            hb4 = await clients[4].wait("HEARTBEAT", timeout=10)
            assert (hb3.type, hb3.custom_mode) == (mavlink.MAV_TYPE_FIXED_WING, MANUAL)
            assert (hb4.type, hb4.custom_mode) == (mavlink.MAV_TYPE_QUADROTOR, 0)  # STABILIZE
            await until(swarm, lambda: swarm.vehicle(4).ready, WALL)
            for key in (3, 4):
                c = clients[key]
                guided = GUIDED if key == 3 else mavlink.COPTER_MODE_GUIDED
                assert await c.command(mavlink.MAV_CMD_DO_SET_MODE, 1, guided, target=key) == 0
                assert await c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=key) == 0
            takeoff = mavlink.MAV_CMD_NAV_TAKEOFF
            assert await clients[3].command(takeoff, 0, 0, 0, 0, 0, 0, 20, target=3) == FAILED
            assert await clients[4].command(takeoff, 0, 0, 0, 0, 0, 0, 20, target=4) == ACCEPTED
            await until(swarm, lambda: -swarm.state.pos[3, 2] >= 19.0, WALL)
            assert float(swarm.state.pos[2, 2]) == 0.0  # the plane is still on the ground
            assert float(np.hypot(*swarm.state.vel[3, :2])) < 0.5  # the copter hovers
        finally:
            for c in clients.values():
                c.close()


async def test_auto_mission_flies_over_its_waypoints(plane: tuple[Swarm, Client]) -> None:
    """AUTO on ArduPlane: each waypoint is flown over (MISSION_ITEM_REACHED), not circled."""
    swarm, c = plane
    geo = swarm.vehicle(1).ctx.geo
    items = []
    for k, (n, e) in enumerate([(0.0, 0.0), (500.0, 0.0), (500.0, 500.0), (0.0, 500.0)]):
        lat, lon, _ = geo.point_to_global(n, e, 0.0)  # item 0 is home
        m = item(k, round(lat * 1e7), round(lon * 1e7), 60.0)
        m.target_system = 1
        items.append(m)
    assert await upload(c, items, target=1) == 0
    await until(swarm, lambda: swarm.vehicle(1).ready, WALL)
    await airborne_guided(swarm, c)
    reached = c.expect("MISSION_ITEM_REACHED", lambda m: m.seq == 3)
    t0 = swarm.sim_time
    assert await set_mode(c, AUTO) == ACCEPTED
    async with asyncio.timeout(WALL):
        await reached
    assert swarm.sim_time - t0 < 150.0  # ~1.7 km at 22 m/s: flown over, not circled
    seqs = [m.seq for m in c.received if m.get_type() == "MISSION_ITEM_REACHED"]
    assert seqs[-3:] == [1, 2, 3]
