"""Options and less common paths: mission-file swarms (fixed-wing), shared port, TCP, several
clients, GCS failsafe, fence, COMMAND_INT, SET_MODE, latency/duplication faults, > 255 vehicles."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_alliance.mission import load_mission
from sitl_mock import Swarm, SwarmConfig
from sitl_mock.params import encode_value
from sitl_mock.physics import Ctrl
from sitl_mock.swarm import SLOW_TICK_HZ

from .conftest import Client, connect, until
from .test_missions import item, upload
from .test_protocol import ACCEPTED, VEL_ACC_Z, setpoint, stream_setpoints, take_off

pytestmark = pytest.mark.network
PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper_drones2022.yaml"


async def test_mission_file_fixed_wing_flight() -> None:
    cfg = SwarmConfig.from_mission(load_mission(PAPER), speedup=50.0)
    async with Swarm(cfg) as swarm:
        c = await connect(swarm, 4)
        try:
            c.addr = ("127.0.0.1", swarm.ports[4])
            lpn = await c.wait("LOCAL_POSITION_NED")
            assert (lpn.x, lpn.y) == (100.0, 0.0)  # mission frame: start (100, 0)
            await swarm.wait_sim_time(1.5, timeout=5)
            assert await c.command(176, 1, 4, target=4) == ACCEPTED
            assert await c.command(400, 1, target=4) == ACCEPTED
            assert await c.command(22, 0, 0, 0, 0, 0, 0, 100, target=4) == ACCEPTED
            await c.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == 2, timeout=10)
            st = swarm.true_state()
            i = st.index(4)
            assert st.positions[i, 2] == pytest.approx(-100, abs=0.6)
            heading = math.degrees(math.atan2(st.velocities[i, 1], st.velocities[i, 0]))
            assert heading == pytest.approx(45.0, abs=1.0)  # took off along the cruise heading
            # a zero-velocity setpoint cannot stop a fixed-wing: it keeps v_min
            t_end = swarm.sim_time + 20
            while swarm.sim_time < t_end:
                c.send(setpoint(0.0, 0.0, z=-100.0, target=4))
                await swarm.wait_sim_time(swarm.sim_time + 0.1, timeout=5)
                speed = float(np.linalg.norm(swarm.true_state().velocities[i, :2]))
                assert speed >= cfg.v_min - 1e-9
            v = 12.5 / math.sqrt(2)
            t_end = swarm.sim_time + 20
            while swarm.sim_time < t_end:
                c.send(setpoint(v, v, z=-100.0, target=4))
                await swarm.wait_sim_time(swarm.sim_time + 0.1, timeout=5)
            np.testing.assert_allclose(swarm.true_state().velocities[i, :2], [v, v], atol=0.05)
        finally:
            c.close()


async def test_shared_port_routes_by_sysid() -> None:
    async with Swarm(SwarmConfig(count=3, speedup=20.0, shared_port=True)) as swarm:
        assert len(set(swarm.ports.values())) == 1
        c = await connect(swarm, 1)
        try:
            await swarm.wait_sim_time(swarm.sim_time + 2, timeout=5)
            await c.flush(swarm)  # one socket for all three: everything sent until now is here
            sysids = {m.get_srcSystem() for m in c.received if m.get_type() == "HEARTBEAT"}
            assert sysids == {1, 2, 3}  # 1 Hz each: every one in 2 s
            ack = c.expect("COMMAND_ACK")
            c.send(mavlink.MAVLink_command_long_message(3, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
            async with asyncio.timeout(5):
                assert (await ack).get_srcSystem() == 3
            c.send(mavlink.MAVLink_command_long_message(9, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
            await until(swarm, lambda: swarm.shared_counters["rx_wrong_target"] == 1)
            await c.flush(swarm)
            acks = [
                m.get_srcSystem()
                for m in c.received
                if m.get_type() == "COMMAND_ACK" and m.command == 512
            ]
            assert acks == [3]
        finally:
            c.close()


async def test_tcp_link() -> None:
    async with Swarm(SwarmConfig(count=2, speedup=20.0, tcp=True)) as swarm:
        assert swarm.urls(2)["mavsdk_tcp"].startswith("tcpout://127.0.0.1:")
        async with asyncio.timeout(10):
            reader, writer = await asyncio.open_connection("127.0.0.1", swarm.tcp_ports[2])
            mav = mavlink.MAVLink(None, 255, 190)
            parser = mavlink.MAVLink(None)
            writer.write(
                mavlink.MAVLink_command_long_message(2, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(mav)
            )
            await writer.drain()
            seen: set[str] = set()
            while "COMMAND_ACK" not in seen or "HEARTBEAT" not in seen:
                for m in parser.parse_buffer(await reader.read(4096)) or []:
                    seen.add(m.get_type())
                    assert m.get_srcSystem() == 2
            writer.close()
            await writer.wait_closed()
        assert "AUTOPILOT_VERSION" in seen


async def test_two_clients_watch_one_vehicle() -> None:
    async with Swarm(SwarmConfig(count=2, speedup=20.0)) as swarm:
        a, b = await connect(swarm, 2), await connect(swarm, 2)
        try:
            await asyncio.gather(a.wait("HEARTBEAT"), b.wait("HEARTBEAT"))
            ack_b = b.expect("COMMAND_ACK")
            assert await a.command(512, 148, target=2) == ACCEPTED
            async with asyncio.timeout(5):
                assert (await ack_b).target_system == 255  # both see the answer
        finally:
            a.close()
            b.close()


@pytest.mark.parametrize(("action", "mode"), [(1, "RTL"), (2, "AUTO"), (5, "LAND")])
async def test_gcs_failsafe(action: int, mode: str) -> None:
    async with Swarm(SwarmConfig(count=2, speedup=20.0)) as swarm:
        c = await connect(swarm, 2)
        try:
            geo = swarm._ctx.geo
            lat, lon, _ = geo.point_to_global(60.0, 20.0, 0.0)
            items = [item(0, 0, 0, 0.0), item(1, round(lat * 1e7), round(lon * 1e7), 10.0)]
            assert await upload(c, items) == 0
            await take_off(swarm, c, "ardupilot", 10.0)
            await stream_setpoints(swarm, c, 2.0, vx=1.0, vy=0.0)
            timeout_s = 5.0
            # only a HEARTBEAT resets ArduCopter's GCS-failsafe timer: the last one goes out
            # after last_sent and is handled before the PARAM_SETs after it are echoed
            last_sent = swarm.sim_time
            c.heartbeat()
            for name, value in (("FS_GCS_ENABLE", float(action)), ("FS_GCS_TIMEOUT", timeout_s)):
                await c.request(
                    mavlink.MAVLink_param_set_message(2, 1, name.encode(), value, 6),
                    "PARAM_VALUE",
                    lambda m, n=name: bool(m.param_id == n),  # type: ignore[misc]
                )
            echoed = swarm.sim_time  # it was handled before its echo arrived
            # The vehicle last heard the GCS in [last_sent, echoed]; the failsafe fires at the
            # first slow tick (5 Hz of sim time) a timeout after that, and not before.
            v = swarm.vehicle(2)
            t_fired = await until(swarm, lambda: v.mode.name != "GUIDED", timeout=20)
            tick_s = 1.0 / SLOW_TICK_HZ
            assert last_sent + timeout_s <= t_fired <= echoed + timeout_s + tick_s + 1e-6
            assert swarm.true_state().modes[1] == mode
            assert swarm.counters(2)["gcs_failsafes"] == 1
            if mode == "AUTO":
                await c.wait("MISSION_ITEM_REACHED", lambda m: m.seq == 1, timeout=10)
        finally:
            c.close()


async def test_fence_breach_triggers_rtl() -> None:
    async with Swarm(SwarmConfig(count=2, speedup=20.0)) as swarm:
        c = await connect(swarm, 2)
        try:
            geo = swarm._ctx.geo
            corners = [(-50, -50), (-50, 100), (50, 100), (50, -50)]
            fence = []
            for k, (n, e) in enumerate(corners):
                lat, lon, _ = geo.point_to_global(n, e, 0.0)
                fence.append(
                    mavlink.MAVLink_mission_item_int_message(
                        2, 1, k, 5, 5001, 0, 1, 4, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 0, 1
                    )
                )
            assert await upload(c, fence, mtype=1) == 0
            await c.request(
                mavlink.MAVLink_param_set_message(2, 1, b"FENCE_ENABLE", 1.0, 6),
                "PARAM_VALUE",
                lambda m: m.param_id == "FENCE_ENABLE",
            )
            await take_off(swarm, c, "ardupilot", 10.0)
            await stream_setpoints(swarm, c, 20.0, vx=5.0, vy=0.0)
            assert swarm.counters(2)["fence_breaches"] == 1
            assert swarm.true_state().modes[1] == "RTL"
        finally:
            c.close()


async def test_command_int_set_mode_message_and_reposition() -> None:
    async with Swarm(SwarmConfig(count=2, speedup=20.0)) as swarm:
        c = await connect(swarm, 2)
        try:
            await swarm.wait_sim_time(1.5, timeout=5)
            # legacy SET_MODE -> GUIDED: no COMMAND_ACK on ArduPilot, the mode-change HEARTBEAT
            await c.request(
                mavlink.MAVLink_set_mode_message(2, 1, 4), "HEARTBEAT", lambda m: m.custom_mode == 4
            )
            assert swarm.vehicle(2).mode.name == "GUIDED"
            await take_off(swarm, c, "ardupilot", 10.0)
            lat, lon, _ = swarm._ctx.geo.point_to_global(40.0, 20.0, 0.0)
            ack = c.expect("COMMAND_ACK", lambda m: m.command == 192)
            c.send(
                mavlink.MAVLink_command_int_message(
                    2, 1, 6, 192, 0, 0, -1, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 12.0
                )
            )
            async with asyncio.timeout(5):
                assert (await ack).result == ACCEPTED
            await swarm.wait_sim_time(swarm.sim_time + 30, timeout=60)
            np.testing.assert_allclose(swarm.true_state().positions[1], [40, 20, -12], atol=0.5)
        finally:
            c.close()


async def test_latency_and_duplication() -> None:
    async with Swarm(SwarmConfig(count=2, speedup=20.0)) as swarm:
        c = await connect(swarm, 2)
        try:
            swarm.faults(2).set(latency_s=1.0)
            t0 = swarm.sim_time
            assert await c.command(512, 148, target=2) == ACCEPTED
            # 1 s in, 1 s out, of sim time (delays are kept on the sim clock, however late the
            # loop runs; a float ulp of slack for the sums of sim steps)
            assert swarm.sim_time - t0 >= 2.0 - 1e-9
            swarm.faults(2).set(latency_s=0.0, duplicate=1.0)
            await swarm.wait_sim_time(swarm.sim_time + 1.5, timeout=5)  # delayed frames land
            await c.flush(swarm)
            start = len(c.received)  # both copies of a frame go out together: none split here
            await swarm.wait_sim_time(swarm.sim_time + 3, timeout=5)
            await c.flush(swarm)
            seqs = [m.get_seq() for m in c.received[start:] if m.get_type() == "HEARTBEAT"]
            assert len(set(seqs)) >= 2 and all(seqs.count(q) == 2 for q in seqs)  # 1 Hz, 3 s
            swarm.faults(2).clear()
            assert swarm.faults(2).config.perfect_link
        finally:
            c.close()


async def test_more_than_255_vehicles_are_keyed_by_number() -> None:
    async with Swarm(SwarmConfig(count=300, speedup=20.0)) as swarm:
        assert swarm.keys == tuple(range(1, 301))
        assert swarm.vehicle(300).sysid == 45 and len(set(swarm.ports.values())) == 300
        c: Client = await connect(swarm, 300)
        try:
            hb = await c.wait("HEARTBEAT")
            assert hb.get_srcSystem() == 45
        finally:
            c.close()


def test_vel_acc_z_mask_flies_velocity_and_acceleration_at_a_held_altitude() -> None:
    """VEL_ACC_Z (the mask the setpoints above use) ignores x, y, yaw and yaw rate: the vehicle
    follows the velocity with the acceleration fed forward and holds z (no sockets)."""
    p = mavlink
    ignored = (
        p.POSITION_TARGET_TYPEMASK_X_IGNORE | p.POSITION_TARGET_TYPEMASK_Y_IGNORE
        | p.POSITION_TARGET_TYPEMASK_YAW_IGNORE | p.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    )  # fmt: skip
    assert ignored == VEL_ACC_Z
    sw = Swarm(SwarmConfig(count=2, autopilot="ardupilot"))
    v = sw.vehicles[1]
    v.mode = v.p.guided_mode
    v.armed = True
    s = sw.state
    s.ctrl[1] = Ctrl.HOLD
    s.pos[1] = (5.0, 20.0, -10.0)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sp = setpoint(2.0, -1.0, z=-12.0, ax=0.3, ay=-0.2, target=v.sysid)
    sw._deliver(1, bytes(sp.pack(gcs)))
    assert v.counters["setpoints_accepted"] == 1
    assert s.ctrl[1] == Ctrl.VELOCITY and s.use_acc_ff[1] and not s.use_vz[1]
    np.testing.assert_allclose(s.target_vel[1], [2.0, -1.0, 0.0])
    np.testing.assert_allclose(s.target_acc[1], [0.3, -0.2, 0.0])
    assert s.hold_z[1] == -12.0 and math.isnan(s.yaw_target[1])
    # and the vehicle flies it: 2 m/s north, 1 m/s west, at 12 m
    for _ in range(500):
        sw._step(1.0 / sw.cfg.sim_rate_hz, slow=False)
        sw._deliver(1, bytes(setpoint(2.0, -1.0, z=-12.0, target=v.sysid).pack(gcs)))
    np.testing.assert_allclose(s.vel[1, :2], [2.0, -1.0], atol=0.05)
    assert s.pos[1, 2] == pytest.approx(-12.0, abs=0.1)


@pytest.mark.parametrize(("gf_action", "mode"), [(2, "HOLD"), (3, "RTL"), (5, "LAND")])
def test_px4_fence_breach_takes_the_gf_action(gf_action: int, mode: str) -> None:
    """PX4 names the fence action in GF_ACTION (it has no FENCE_ACTION): a breach switches to
    it. (The breach used to look up FENCE_ACTION, a KeyError that stopped the swarm's loop.)"""
    sw = Swarm(SwarmConfig(count=2, autopilot="px4"))
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    geo = sw._ctx.geo
    v = sw.vehicle(2)

    def send(msg: mavlink.MAVLink_message) -> None:
        sw._deliver(1, bytes(msg.pack(gcs)))

    corners = [(-50.0, -50.0), (-50.0, 100.0), (50.0, 100.0), (50.0, -50.0)]
    send(mavlink.MAVLink_mission_count_message(2, 1, len(corners), 1))
    for k, (n, e) in enumerate(corners):
        lat, lon, _ = geo.point_to_global(n, e, 0.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
        vertex = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
        item_int = mavlink.MAVLink_mission_item_int_message
        send(item_int(2, 1, k, 5, vertex, 0, 1, len(corners), 0, 0, 0, x, y, 0, 1))
    assert len(v.mission.missions[1]) == 4
    wire = encode_value(gf_action, integer=True, bytewise=True)  # PX4's INT32 encoding
    send(mavlink.MAVLink_param_set_message(2, 1, b"GF_ACTION", wire, 6))
    assert v.params.values["fence_enable"] == gf_action
    v.mode = v.p.guided_mode
    v.armed = True
    sw.state.ctrl[1] = Ctrl.HOLD
    sw.state.pos[1] = (80.0, 20.0, -10.0)  # north of the fence
    sw._step(1.0 / sw.cfg.sim_rate_hz, slow=True)
    assert v.counters["fence_breaches"] == 1
    assert v.mode.name == mode
